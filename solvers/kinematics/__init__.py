"""Kinematic models (Pinocchio): loading, forward kinematics, Jacobians, IK branches (§1).

:mod:`solvers.kinematics.model` — :class:`RobotModel`, :func:`builtin_robots`,
:func:`load_urdf`, :class:`UrdfError`; :mod:`solvers.kinematics.ik` — :func:`ik`,
:func:`ik_branches`, :func:`ik_path` (one continuous branch along a sampled path).
"""
