"""Cartesian motion (§3, §5): paths, orientation interpolation, knot selection, deviation."""
