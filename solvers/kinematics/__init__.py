"""Kinematic models (Pinocchio): loading, forward kinematics, Jacobians, IK branches (§1).

- :mod:`~solvers.kinematics.robot`: :class:`RobotModel` (q: one value per independent joint;
  continuous joints as plain angles, mimic joints following their leader; planning groups);
- :mod:`~solvers.kinematics.batched`: FK and Jacobians of arrays of configurations;
- :mod:`~solvers.kinematics.urdf`: URDF reading and sanitising (kinematic tree only, warnings
  for what is left out); :mod:`~solvers.kinematics.loader`: :func:`load_urdf`;
  :mod:`~solvers.kinematics.builtin`: the built-in robots;
- :mod:`~solvers.kinematics.groups`, :mod:`~solvers.kinematics.branches`: planning-group
  checks, IK branch indicators;
- :mod:`~solvers.kinematics.dls`: the damped-least-squares solver (one pose, or many at once);
  :mod:`~solvers.kinematics.ik_pose`: one pose, its branches, the workspace distance;
  :mod:`~solvers.kinematics.ik_follow`: one branch along a path; :mod:`~solvers.kinematics.ik`
  and :mod:`~solvers.kinematics.model` keep the older import paths.
"""
