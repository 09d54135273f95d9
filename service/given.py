"""Validation of a trajectory the client sends back to be sampled (``SampleRequest.trajectory``).

The client's ``GivenTrajectory`` (a ``PiecewiseTrajectory`` a Plan returned, with its joint
names) becomes a :class:`solvers.trajectory.Trajectory` only once it is known to be sane:
joint names present, unique and within the joint cap; breakpoints finite, from 0, strictly
increasing, with at most :func:`max_pieces` pieces; every piece with one polynomial per
joint, at most :data:`MAX_COEFFICIENTS` coefficients each, every number finite; and a bound
of every value, velocity and acceleration on each piece finite, so sampling can never yield
an infinity or a NaN. Errors name the field path (``trajectory.trajectory.pieces[3]
.joints[1].coefficients[2]``) with the value.
"""

from __future__ import annotations

import math

import numpy as np
from isochron.v1 import isochron_pb2 as pb

from service import errors
from service.config import ServerConfig
from solvers.trajectory import Trajectory

#: coefficients per polynomial (quintics and septics have 6 and 8)
MAX_COEFFICIENTS = 16
_PATH = "trajectory"


def max_pieces(config: ServerConfig) -> int:
    """Pieces a given trajectory may have: as many as any method may return (a grid-point
    cap's worth beside one per waypoint)."""
    return config.max_grid_points + config.max_waypoints


def _fmt(value: float) -> str:
    return repr(float(value))


def validate_given(given: pb.GivenTrajectory, config: ServerConfig) -> tuple[list[str],
                                                                          Trajectory]:
    """The joint names and the Trajectory of ``given``, or INVALID_ARGUMENT."""
    names = list(given.joint_names)
    npath = f"{_PATH}.joint_names"
    if not names:
        raise errors.invalid(errors.JOINT_COUNT_MISMATCH, npath, "at least one joint name")
    if len(names) > config.max_joints:
        raise errors.invalid(errors.REQUEST_TOO_LARGE, npath,
                             f"{len(names)} joints is over the cap of {config.max_joints}")
    seen: set[str] = set()
    for i, name in enumerate(names):
        if not name or name in seen:
            raise errors.invalid(errors.DUPLICATE_JOINT if name else errors.UNKNOWN_JOINT,
                                 f"{npath}[{i}]", f"joint name {errors.shown(name)} is "
                                 + ("listed twice" if name else "empty"))
        seen.add(name)
    traj = given.trajectory
    tpath = f"{_PATH}.trajectory"
    pieces = len(traj.pieces)
    if pieces == 0:
        raise errors.invalid(errors.INVALID_VALUE, f"{tpath}.pieces", "at least one piece")
    if pieces > max_pieces(config):
        raise errors.invalid(errors.REQUEST_TOO_LARGE, f"{tpath}.pieces",
                             f"{pieces} pieces is over the cap of {max_pieces(config)}")
    breaks = np.asarray(traj.breakpoints, dtype=float)
    bpath = f"{tpath}.breakpoints"
    if len(breaks) != pieces + 1:
        raise errors.invalid(errors.INVALID_VALUE, bpath,
                             f"{len(breaks)} breakpoints for {pieces} pieces (need pieces + 1)")
    bad = np.flatnonzero(~np.isfinite(breaks))
    if len(bad):
        raise errors.invalid(errors.INVALID_NUMBER, f"{bpath}[{bad[0]}]",
                             f"must be finite, got {_fmt(breaks[bad[0]])}")
    if breaks[0] != 0.0:
        raise errors.invalid(errors.INVALID_TIME, f"{bpath}[0]",
                             f"must be 0, got {_fmt(breaks[0])}")
    steps = np.diff(breaks)
    bad = np.flatnonzero(steps <= 0)
    if len(bad):
        i = int(bad[0]) + 1
        raise errors.invalid(errors.NON_INCREASING_TIMES, f"{bpath}[{i}]",
                             f"{_fmt(breaks[i])} s is not after {_fmt(breaks[i - 1])} s")
    dof = len(names)
    order = 1
    for i, piece in enumerate(traj.pieces):
        if len(piece.joints) != dof:
            raise errors.invalid(errors.JOINT_COUNT_MISMATCH, f"{tpath}.pieces[{i}].joints",
                                 f"{len(piece.joints)} polynomials for {dof} joints")
        for j, poly in enumerate(piece.joints):
            k = len(poly.coefficients)
            if k > MAX_COEFFICIENTS:
                raise errors.invalid(
                    errors.REQUEST_TOO_LARGE, f"{tpath}.pieces[{i}].joints[{j}].coefficients",
                    f"{k} coefficients is over the cap of {MAX_COEFFICIENTS}")
            order = max(order, k)
    poly = np.zeros((pieces, order, dof))
    harmonic = np.zeros((pieces, 3, dof))
    for i, piece in enumerate(traj.pieces):
        for j, p in enumerate(piece.joints):
            poly[i, :len(p.coefficients), j] = p.coefficients
            harmonic[i, :, j] = (p.sine, p.cosine, p.angular_frequency)
    _finite(poly, harmonic, tpath)
    _bounded(poly, harmonic, steps, tpath)
    return names, Trajectory(breaks, poly, harmonic)


def _finite(poly: np.ndarray, harmonic: np.ndarray, tpath: str) -> None:
    bad = np.argwhere(~np.isfinite(poly))
    if len(bad):
        i, k, j = bad[0]
        raise errors.invalid(errors.INVALID_NUMBER,
                             f"{tpath}.pieces[{i}].joints[{j}].coefficients[{k}]",
                             f"must be finite, got {_fmt(poly[i, k, j])}")
    bad = np.argwhere(~np.isfinite(harmonic))
    if len(bad):
        i, m, j = bad[0]
        name = ("sine", "cosine", "angular_frequency")[m]
        raise errors.invalid(errors.INVALID_NUMBER, f"{tpath}.pieces[{i}].joints[{j}].{name}",
                             f"must be finite, got {_fmt(harmonic[i, m, j])}")


def _bounded(poly: np.ndarray, harmonic: np.ndarray, steps: np.ndarray, tpath: str) -> None:
    """Every position, velocity and acceleration on each piece is bounded by a finite
    number: sum_k |c_k| k!/(k-d)! h^(k-d) + (|sine| + |cosine|) |w|^d for d = 0, 1, 2."""
    order = poly.shape[1]
    h = steps[:, None, None]
    powers = np.arange(order)[None, :, None]
    with np.errstate(over="ignore", invalid="ignore"):
        for d in range(3):
            falling = np.array([math.perm(k, d) for k in range(order)], dtype=float)
            terms = np.abs(poly) * falling[None, :, None] * h ** np.maximum(powers - d, 0)
            bound = terms.sum(axis=1) + (np.abs(harmonic[:, 0]) + np.abs(harmonic[:, 1])) \
                * np.abs(harmonic[:, 2]) ** d
            bad = np.argwhere(~np.isfinite(bound) | (bound > 1e150))
            if len(bad):
                i, j = bad[0]
                what = ("positions", "velocities", "accelerations")[d]
                raise errors.invalid(errors.TRAJECTORY_OUT_OF_RANGE,
                                     f"{tpath}.pieces[{i}].joints[{j}]",
                                     f"its {what} are not bounded by a finite number over the "
                                     f"piece's {_fmt(steps[i])} s")
