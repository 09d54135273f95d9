"""Isochron's solvers: trajectory methods, checks and kinematics. Knows nothing of gRPC."""
