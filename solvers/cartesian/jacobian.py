"""Jacobian inverses for the task-space methods (lecture eq. 1-2): q_dot = J^-1(q) x_dot.

The task Jacobian is the rows of the robot's task mask (position first; a SCARA controls
x, y, z and the yaw, the planar arm x and y). Square: the inverse; redundant (more joints
than task rows): the Moore-Penrose pseudo-inverse; near a singularity (smallest singular
value below a threshold sigma_0) the damped least-squares inverse
``J^+ = V diag(sigma_i / (sigma_i^2 + lambda^2)) U^T`` with
``lambda^2 = lambda_max^2 (1 - (sigma_min / sigma_0)^2)`` (Nakamura & Hanafusa; Maciejewski),
which keeps joint speeds finite at the price of a tracking error.
"""

from __future__ import annotations

import numpy as np


def task_velocity(robot, xdot6: np.ndarray) -> np.ndarray:
    """The task-mask components of a (…, 6) tool velocity (v, omega)."""
    return np.asarray(xdot6, dtype=float)[..., list(robot.task_mask)]


def dls_inverse(jac: np.ndarray, sigma0: float, lambda_max: float):
    """(J^+ damped, sigma_min, lambda^2) for a (k, n) task Jacobian with k <= n."""
    u, sig, vt = np.linalg.svd(jac, full_matrices=False)
    smin = float(sig[-1]) if sig.size else 0.0
    lam2 = 0.0
    if smin < sigma0:
        lam2 = lambda_max**2 * (1.0 - (smin / sigma0) ** 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        gain = np.where(sig**2 + lam2 > 0, sig / (sig**2 + lam2), 0.0)
    return (vt.T * gain) @ u.T, smin, lam2
