"""The lecture's joint-space interpolants (§4), one module per method.

Importing the registry first means ``from solvers.interpolants import cubic_spline`` works
on its own: otherwise the module would import :mod:`solvers.methods`, whose registry would
import the half-initialised module back (a circular import without ``METHOD``).
"""

import solvers.methods  # noqa: F401  (load the registry before any method module)
