"""Rotation logarithm and its Jacobian for arrays of rotations (vectorised over samples).

``log3_many`` is Pinocchio's ``log3`` (the rotation vector ω, |ω| = θ ∈ [0, π]) and
``jlog3_many`` its ``Jlog3`` (the inverse right Jacobian of SO(3) at ω:
I + ½[ω]× + (1/θ² − (1 + cos θ)/(2 θ sin θ)) [ω]×²), for m rotations at once; θ from
atan2(sin, cos). Within 1e-4 rad of θ = π, where the closed forms lose digits, those samples
go through Pinocchio one by one.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

_NEAR_PI = np.pi - 1e-4  # closed forms lose digits as sin θ → 0
_SMALL = 1e-5


def _skew(w: np.ndarray) -> np.ndarray:
    k = np.zeros((w.shape[0], 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    k[:, 1, 0], k[:, 2, 0], k[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
    return k


def log3_many(rot: np.ndarray) -> np.ndarray:
    """Rotation vectors (m, 3) of rotations (m, 3, 3)."""
    rot = np.asarray(rot, dtype=float)
    cos = (np.trace(rot, axis1=1, axis2=2) - 1.0) / 2.0
    vee = np.stack([rot[:, 2, 1] - rot[:, 1, 2], rot[:, 0, 2] - rot[:, 2, 0],
                    rot[:, 1, 0] - rot[:, 0, 1]], axis=1)
    sin = 0.5 * np.linalg.norm(vee, axis=1)
    theta = np.arctan2(sin, cos)  # well conditioned everywhere, unlike arccos near 0 and π
    small = theta < _SMALL
    factor = np.where(small, 0.5 + theta**2 / 12.0, theta / (2.0 * np.where(small, 1.0, sin)))
    out = factor[:, None] * vee
    for i in np.flatnonzero(theta > _NEAR_PI):
        out[i] = pin.log3(rot[i])
    return out


def jlog3_many(omega: np.ndarray) -> np.ndarray:
    """Jlog3 (m, 3, 3) at rotation vectors omega (m, 3)."""
    omega = np.asarray(omega, dtype=float)
    theta = np.linalg.norm(omega, axis=1)
    k = _skew(omega)
    small = theta < _SMALL
    t = np.where(small, 1.0, theta)
    coef = np.where(small, 1.0 / 12.0 + theta**2 / 720.0,
                    1.0 / t**2 - (1.0 + np.cos(t)) / (2.0 * t * np.sin(np.minimum(t, _NEAR_PI))))
    out = np.eye(3)[None] + 0.5 * k + coef[:, None, None] * (k @ k)
    for i in np.flatnonzero(theta > _NEAR_PI):
        out[i] = pin.Jlog3(pin.exp3(omega[i]))
    return out
