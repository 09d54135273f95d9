"""Orientation along a Cartesian segment, three ways (lecture §3, eq. 4-7).

- :class:`Slerp`: rotation about the single fixed axis k by theta(u) = theta * u (eq. 7),
  quaternion spherical linear interpolation, always the short way (q and -q are the same
  rotation, so the end quaternion is flipped when q0 . q1 < 0). Constant angular velocity.
- :class:`EulerZYZ`: linear interpolation of Z-Y-Z Euler angles (eq. 4-6), intrinsic
  rotations ``R = Rz(phi) Ry(theta) Rz(psi)``; valid rotations, but the axis of rotation
  wanders (the lecture's "not intuitive").
- :class:`MatrixDiagnostic`: element-wise interpolation ``M(u) = (1-u) R0 + u R1``. A
  diagnostic only: the intermediate matrices are not orthonormal, and
  :func:`orthonormality_error` ``= ||M^T M - I||_F`` says by how much. No motion is ever
  planned with it (see :func:`solvers.cartesian.request.prepare`).

Quaternions are ``(x, y, z, w)`` arrays, as on the wire. Every interpolator maps the segment
parameter ``u in [0, 1]`` (arrays of shape (m,)) to rotation matrices (m, 3, 3) and gives the
angular velocity per unit u in the base frame, (m, 3), for task-space velocities.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from solvers.problem import Reason, SolverError

# ---------------------------------------------------------------------------- basics


def normalize_quaternion(q: np.ndarray, index: int | None = None) -> np.ndarray:
    """Unit quaternion (x, y, z, w); a zero or non-finite one is INVALID_PATH."""
    q = np.asarray(q, dtype=float).reshape(4)
    n = float(np.linalg.norm(q))
    if not np.all(np.isfinite(q)) or n < 1e-9:
        where = "" if index is None else f" at point {index}"
        raise SolverError(Reason.INVALID_PATH,
                          f"orientation quaternion{where} is zero or not finite")
    return q / n


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of unit quaternions. q: (4,) or (m, 4) -> (3, 3) or (m, 3, 3)."""
    q = np.asarray(q, dtype=float)
    single = q.ndim == 1
    q = np.atleast_2d(q)
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    r = np.empty((q.shape[0], 3, 3))
    r[:, 0, 0] = 1 - 2 * (y * y + z * z)
    r[:, 0, 1] = 2 * (x * y - z * w)
    r[:, 0, 2] = 2 * (x * z + y * w)
    r[:, 1, 0] = 2 * (x * y + z * w)
    r[:, 1, 1] = 1 - 2 * (x * x + z * z)
    r[:, 1, 2] = 2 * (y * z - x * w)
    r[:, 2, 0] = 2 * (x * z - y * w)
    r[:, 2, 1] = 2 * (y * z + x * w)
    r[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return r[0] if single else r


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b, (x, y, z, w) convention, broadcasting over leading axes."""
    ax, ay, az, aw = np.moveaxis(np.asarray(a, dtype=float), -1, 0)
    bx, by, bz, bw = np.moveaxis(np.asarray(b, dtype=float), -1, 0)
    return np.stack([
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ], axis=-1)


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    q = np.array(q, dtype=float)
    q[..., :3] *= -1.0
    return q


def rotation_angle(r_a: np.ndarray, r_b: np.ndarray) -> np.ndarray:
    """Angle (rad) of the rotation between r_a and r_b: ``angle(R_a^T R_b)``. (m,3,3) -> (m,)."""
    rel = np.einsum("...ji,...jk->...ik", r_a, r_b)
    tr = np.trace(rel, axis1=-2, axis2=-1)
    # acos is ill-conditioned near 0: use atan2(|axial vector|, (tr-1)/2).
    ax = np.stack([rel[..., 2, 1] - rel[..., 1, 2], rel[..., 0, 2] - rel[..., 2, 0],
                   rel[..., 1, 0] - rel[..., 0, 1]], axis=-1)
    return np.arctan2(0.5 * np.linalg.norm(ax, axis=-1), 0.5 * (tr - 1.0))


def rotation_vector(rel: np.ndarray) -> np.ndarray:
    """Rotation vectors (m, 3) of rotation matrices (m, 3, 3): angle times unit axis.

    From the axial vector ``a = (R32 - R23, R13 - R31, R21 - R12) = 2 sin(theta) u`` and
    ``theta = atan2(|a| / 2, (tr R - 1) / 2)``; within 1e-3 rad of a half turn (where ``a``
    vanishes) SciPy's quaternion route is used for those rows.
    """
    ax = np.stack([rel[:, 2, 1] - rel[:, 1, 2], rel[:, 0, 2] - rel[:, 2, 0],
                   rel[:, 1, 0] - rel[:, 0, 1]], axis=-1)
    n = np.linalg.norm(ax, axis=1)
    theta = np.arctan2(0.5 * n, 0.5 * (np.trace(rel, axis1=1, axis2=2) - 1.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(n > 1e-12, theta / n, 0.5)
    out = f[:, None] * ax
    far = theta > np.pi - 1e-3
    if np.any(far):
        out[far] = Rotation.from_matrix(rel[far]).as_rotvec()
    return out


def rot_z(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1),
                     np.stack([z, z, o], -1)], -2)


def rot_y(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1),
                     np.stack([-s, z, c], -1)], -2)


def zyz_to_matrix(angles: np.ndarray) -> np.ndarray:
    """R = Rz(phi) Ry(theta) Rz(psi). angles: (..., 3) -> (..., 3, 3)."""
    a = np.asarray(angles, dtype=float)
    return rot_z(a[..., 0]) @ rot_y(a[..., 1]) @ rot_z(a[..., 2])


def matrix_to_zyz(r: np.ndarray, phi_hint: float = 0.0) -> np.ndarray:
    """Z-Y-Z angles (phi, theta, psi), theta in [0, pi], of one rotation matrix (3, 3).

    At the gimbal lock (theta = 0 or pi) only phi + psi (or phi - psi) is defined; phi is then
    taken as ``phi_hint`` (the other end's phi, so the interpolation does not spin needlessly).
    """
    r = np.asarray(r, dtype=float)
    cth = float(np.clip(r[2, 2], -1.0, 1.0))
    sth = float(np.hypot(r[0, 2], r[1, 2]))
    theta = float(np.arctan2(sth, cth))
    if sth > 1e-9:
        phi = float(np.arctan2(r[1, 2], r[0, 2]))
        psi = float(np.arctan2(r[2, 1], -r[2, 0]))
    else:
        phi = phi_hint
        if cth > 0:  # R = Rz(phi + psi)
            total = float(np.arctan2(r[1, 0], r[0, 0]))
            psi = total - phi
        else:  # R = Rz(phi) Ry(pi) Rz(psi) = Rz(phi - psi) Ry(pi)
            diff = float(np.arctan2(-r[0, 1], -r[0, 0]))
            psi = phi - diff
        psi = float(np.arctan2(np.sin(psi), np.cos(psi)))
    return np.array([phi, theta, psi])


def orthonormality_error(m: np.ndarray) -> np.ndarray:
    """Frobenius norm ``||M^T M - I||`` of (..., 3, 3) matrices; 0 for a rotation."""
    mtm = np.einsum("...ji,...jk->...ik", m, m)
    return np.linalg.norm(mtm - np.eye(3), axis=(-2, -1))


# ---------------------------------------------------------------------------- interpolators


class Slerp:
    """Quaternion SLERP from q0 to q1, the short way (lecture eq. 7).

    R(u) = R0 Rot(k, u theta): a rotation about the fixed axis k (body frame of R0, which is
    also the body frame of R1 for this axis) at the constant rate theta per unit u.
    """

    kind = "slerp"
    planned = True

    def __init__(self, q0: np.ndarray, q1: np.ndarray) -> None:
        q0 = normalize_quaternion(q0)
        q1 = normalize_quaternion(q1)
        if float(np.dot(q0, q1)) < 0.0:  # q and -q: take the short way
            q1 = -q1
        self.q0, self.q1 = q0, q1
        rel = quat_multiply(quat_conjugate(q0), q1)  # rotation from frame 0 to frame 1
        s = float(np.linalg.norm(rel[:3]))
        self.angle = 2.0 * float(np.arctan2(s, rel[3]))  # in [0, pi]
        self.axis_body = rel[:3] / s if s > 1e-15 else np.array([0.0, 0.0, 1.0])
        self.r0 = quat_to_matrix(q0)
        self.axis_world = self.r0 @ self.axis_body

    def quaternions(self, u: np.ndarray) -> np.ndarray:
        """(m,) -> (m, 4): q0 * (cos(u theta/2), k sin(u theta/2))."""
        u = np.atleast_1d(np.asarray(u, dtype=float))
        half = 0.5 * self.angle * u
        rel = np.concatenate([np.sin(half)[:, None] * self.axis_body[None, :],
                              np.cos(half)[:, None]], axis=1)
        return quat_multiply(self.q0[None, :], rel)

    def rotations(self, u: np.ndarray) -> np.ndarray:
        return quat_to_matrix(self.quaternions(u))

    def angular_velocity(self, u: np.ndarray) -> np.ndarray:
        """Base-frame angular velocity per unit u, (m, 3): constant theta * k."""
        u = np.atleast_1d(np.asarray(u, dtype=float))
        return np.tile(self.angle * self.axis_world, (u.shape[0], 1))

    def angular_acceleration(self, u: np.ndarray) -> np.ndarray:
        u = np.atleast_1d(np.asarray(u, dtype=float))
        return np.zeros((u.shape[0], 3))

    def total_angle(self) -> float:
        return self.angle


class EulerZYZ:
    """Linear interpolation of intrinsic Z-Y-Z Euler angles (lecture eq. 4-6).

    The end angles are taken so that phi and psi travel less than pi each (unwrapped
    towards the start angles); theta in [0, pi] is unambiguous.
    """

    kind = "euler_zyz"
    planned = True

    def __init__(self, q0: np.ndarray, q1: np.ndarray) -> None:
        r0 = quat_to_matrix(normalize_quaternion(q0))
        r1 = quat_to_matrix(normalize_quaternion(q1))
        a0 = matrix_to_zyz(r0)
        a1 = matrix_to_zyz(r1, phi_hint=a0[0])
        if abs(np.sin(a0[1])) <= 1e-9:  # start at gimbal lock: borrow phi from the end
            a0 = matrix_to_zyz(r0, phi_hint=a1[0])
        for k in (0, 2):  # unwrap phi and psi: the short way for each angle
            a1[k] = a0[k] + np.arctan2(np.sin(a1[k] - a0[k]), np.cos(a1[k] - a0[k]))
        self.a0, self.a1 = a0, a1

    def angles(self, u: np.ndarray) -> np.ndarray:
        u = np.atleast_1d(np.asarray(u, dtype=float))
        return self.a0[None, :] + u[:, None] * (self.a1 - self.a0)[None, :]

    def rotations(self, u: np.ndarray) -> np.ndarray:
        return zyz_to_matrix(self.angles(u))

    def angular_velocity(self, u: np.ndarray) -> np.ndarray:
        """omega = phi' z + theta' Rz(phi) y + psi' Rz(phi) Ry(theta) z, per unit u."""
        a = self.angles(u)
        d = self.a1 - self.a0
        phi, theta = a[:, 0], a[:, 1]
        ez = np.array([0.0, 0.0, 1.0])
        y_axis = np.stack([-np.sin(phi), np.cos(phi), np.zeros_like(phi)], axis=1)
        z_axis = np.stack([np.cos(phi) * np.sin(theta), np.sin(phi) * np.sin(theta),
                           np.cos(theta)], axis=1)
        return d[0] * ez[None, :] + d[1] * y_axis + d[2] * z_axis

    def angular_acceleration(self, u: np.ndarray, du: float = 1e-6) -> np.ndarray:
        u = np.atleast_1d(np.asarray(u, dtype=float))
        return (self.angular_velocity(u + du) - self.angular_velocity(u - du)) / (2 * du)

    def total_angle(self) -> float:
        return float(rotation_angle(self.rotations(np.array([0.0]))[0],
                                    self.rotations(np.array([1.0]))[0]))


class MatrixDiagnostic:
    """Element-wise rotation-matrix interpolation: a diagnostic, never a motion.

    ``rotations`` returns the (non-orthonormal) interpolated matrices themselves; use
    :func:`orthonormality_error` on them.
    """

    kind = "matrix_diagnostic"
    planned = False

    def __init__(self, q0: np.ndarray, q1: np.ndarray) -> None:
        self.r0 = quat_to_matrix(normalize_quaternion(q0))
        self.r1 = quat_to_matrix(normalize_quaternion(q1))

    def rotations(self, u: np.ndarray) -> np.ndarray:
        u = np.atleast_1d(np.asarray(u, dtype=float))[:, None, None]
        return (1.0 - u) * self.r0[None] + u * self.r1[None]

    def angular_velocity(self, u: np.ndarray) -> np.ndarray:
        raise SolverError(Reason.NOT_APPLICABLE, "element-wise matrix interpolation has no angular "
                          "velocity: its matrices are not rotations", not_applicable=True)

    angular_acceleration = angular_velocity

    def total_angle(self) -> float:
        return float(rotation_angle(self.r0, self.r1))

    def max_orthonormality_error(self, samples: int = 101) -> tuple[float, float]:
        """(largest ||M^T M - I||, the u where it occurs) on a uniform sample."""
        u = np.linspace(0.0, 1.0, samples)
        err = orthonormality_error(self.rotations(u))
        i = int(np.argmax(err))
        return float(err[i]), float(u[i])


INTERPOLATORS = {"slerp": Slerp, "euler_zyz": EulerZYZ, "matrix_diagnostic": MatrixDiagnostic}


def make(kind: str, q0: np.ndarray, q1: np.ndarray):
    """The interpolator named ``kind`` between unit quaternions q0 and q1."""
    try:
        cls = INTERPOLATORS[kind]
    except KeyError:
        raise SolverError(Reason.INVALID_PATH, f"unknown orientation interpolation {kind!r}; "
                          f"expected one of {sorted(INTERPOLATORS)}") from None
    return cls(q0, q1)
