"""Kinematic models (Pinocchio): loading, forward kinematics, Jacobians, IK branches (§1)."""
