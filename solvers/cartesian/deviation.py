"""Dense forward-kinematics check of a joint trajectory against the requested Cartesian one.

Definition (lecture §5, textbook §5): at a trajectory time t the realised tool pose
``FK(q(t))`` is compared with the requested pose ``path(s(t))`` **at the same path
parameter**, where ``s(t)`` is the mapping the knots were timed with (so at every knot the
comparison is at the knot's own path parameter, and between knots the path parameter comes
from the time mapping). Position error: Euclidean distance (m) over the task's position
axes; orientation error: the rotation angle of ``R_req^T R_real`` (rad) when the robot
controls all three rotation axes, the norm of the controlled rotation-vector components
otherwise (SCARA: the yaw only), 0 when it controls none (2-DOF planar arm).

For a method that leaves the timing (no waypoint times, a different duration) the same
parameter is undefined; :func:`nearest_mapping` then compares with the closest point of the
path instead (a weaker measure, said so in the diagnostics).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from solvers.cartesian.orientation import rotation_angle


@dataclass
class Measure:
    """Errors on a dense sample, per knot interval and overall."""

    interval_position: np.ndarray  # (k - 1,), m
    interval_orientation: np.ndarray  # (k - 1,), rad
    max_position: float
    max_orientation: float
    s_of_max: float  # path parameter of the largest position error
    samples: int

    def score(self, tol_p: float, tol_o: float) -> float:
        """max(pos / tol_p, ori / tol_o): <= 1 means within tolerance."""
        return float(max(self.max_position / tol_p, self.max_orientation / tol_o))

    def interval_scores(self, tol_p: float, tol_o: float) -> np.ndarray:
        return np.maximum(self.interval_position / tol_p, self.interval_orientation / tol_o)


class PoseErrors:
    """Task-masked pose error between realised and requested poses, vectorised."""

    def __init__(self, task_mask) -> None:
        mask = list(task_mask)
        self.pos_axes = [i for i in mask if i < 3]
        self.rot_axes = [i - 3 for i in mask if i >= 3]

    def __call__(self, p, rot, p_req, rot_req) -> tuple[np.ndarray, np.ndarray]:
        dp = (p - p_req)[:, self.pos_axes]
        pos = np.linalg.norm(dp, axis=1)
        if len(self.rot_axes) == 3:
            ori = rotation_angle(rot_req, rot)
        elif self.rot_axes:
            vec = rotation_vector(rot_req @ np.transpose(rot, (0, 2, 1)))
            ori = np.linalg.norm(vec[:, self.rot_axes], axis=1)
        else:
            ori = np.zeros(p.shape[0])
        return pos, ori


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


def interval_times(knot_t: np.ndarray, per_interval: int) -> np.ndarray:
    """(k - 1, per_interval + 1) sample times, both ends of every interval included."""
    frac = np.linspace(0.0, 1.0, per_interval + 1)
    return knot_t[:-1, None] + frac[None, :] * np.diff(knot_t)[:, None]


def measure(robot, frame, path, errors: PoseErrors, traj, knot_t: np.ndarray, mapping,
            per_interval: int = 16, knot_s: np.ndarray | None = None) -> Measure:
    """Dense check of ``traj`` between the times ``knot_t`` (k,).

    ``mapping(t, q_positions) -> (s, p_req, rot_req)`` gives the requested pose for each
    sample (see :func:`time_mapping` and :func:`nearest_mapping`). With ``knot_s`` (k,) the
    per-interval figures are grouped by the path parameter of each sample (between which
    knots it lies) instead of by time.
    """
    t = interval_times(np.asarray(knot_t, dtype=float), per_interval)
    shape = t.shape
    flat = t.ravel()
    q = traj.evaluate(flat)
    p, rot = robot.fk_many(q, frame)
    s, p_req, rot_req = mapping(flat, p)
    pos, ori = errors(p, rot, p_req, rot_req)
    if knot_s is None:
        ip, io = pos.reshape(shape).max(axis=1), ori.reshape(shape).max(axis=1)
    else:
        k = len(knot_s)
        idx = np.clip(np.searchsorted(knot_s, s, side="right") - 1, 0, k - 2)
        ip, io = np.zeros(k - 1), np.zeros(k - 1)
        np.maximum.at(ip, idx, pos)
        np.maximum.at(io, idx, ori)
    i = int(np.argmax(pos))
    return Measure(ip, io, float(pos.max()), float(ori.max()), float(s[i]), int(flat.size))


def time_mapping(path, s_of_t):
    """Requested pose at the same path parameter, s = s_of_t(t)."""

    def mapping(t, _p):
        s = s_of_t(t)
        p_req, rot_req = path.poses(s)
        return s, p_req, rot_req

    return mapping


def nearest_mapping(path, pos_axes, samples: int = 20001):
    """Requested pose at the path point closest to the realised position (distance to path).

    Dense polyline of the path (``samples`` points), nearest vertex by KD-tree, then the foot
    of the perpendicular on the two adjacent chords.
    """
    s_grid = np.linspace(0.0, 1.0, samples)
    pts = path.positions(s_grid)[:, pos_axes]
    tree = cKDTree(pts)

    def mapping(_t, p):
        x = p[:, pos_axes]
        _, idx = tree.query(x)
        best_s = s_grid[idx].copy()
        best_d = np.full(len(x), np.inf)
        for lo in (idx - 1, idx):
            lo = np.clip(lo, 0, samples - 2)
            a, b = pts[lo], pts[lo + 1]
            ab = b - a
            denom = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
            f = np.clip(np.einsum("ij,ij->i", x - a, ab) / denom, 0.0, 1.0)
            foot = a + f[:, None] * ab
            d = np.linalg.norm(x - foot, axis=1)
            better = d < best_d
            best_d[better] = d[better]
            best_s[better] = (s_grid[lo] + f * (s_grid[lo + 1] - s_grid[lo]))[better]
        p_req, rot_req = path.poses(best_s)
        return best_s, p_req, rot_req

    return mapping
