"""Local evaluation of the parametric trajectory the service returns.

A ``PiecewiseTrajectory`` (see ``proto/isochron/v1/isochron.proto``) is piecewise in time. On
piece ``i`` (``breakpoints[i] <= t <= breakpoints[i+1]``), in the local time
``tau = t - breakpoints[i]`` (s), joint ``j`` moves as

    q_j(tau) = sum_k c[i, k, j] * tau**k + s[i, j] * sin(w[i, j] tau) + c0[i, j] * cos(w[i, j] tau)

with the coefficients lowest order first (rad / s^k), the harmonic amplitudes in rad and
``w`` the angular frequency in rad/s. That covers the lecture's polynomial interpolants
(eq. 8-15), the sinusoidal one (eq. 16), Ruckig's and TOPPRA's outputs. Outside
``[0, duration]`` the end points hold: the position is the end position and every derivative
is zero.

The client only calls the service: this is a small, separate evaluator of the wire format (it
does not import the server's ``solvers`` package). Evaluating it at the same times reproduces
the server's ``Sample`` stream to about 1e-12.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from math import factorial

import numpy as np


@dataclass(frozen=True)
class Trajectory:
    """A piecewise polynomial (plus one harmonic term per piece and joint) in time.

    Attributes
    ----------
    breakpoints : ndarray, shape (n + 1,)
        Piece boundaries in s, non-decreasing, the first 0, the last the duration.
    coefficients : ndarray, shape (n, k, dof)
        Polynomial coefficients per piece, lowest order first, in the local time of the piece.
    harmonic : ndarray, shape (n, 3, dof)
        ``[sine amplitude (rad), cosine amplitude (rad), angular frequency (rad/s)]`` per piece
        and joint (all zero for purely polynomial methods).
    joint_names : tuple of str
        The joints, in the order of the last axis.
    """

    breakpoints: np.ndarray
    coefficients: np.ndarray
    harmonic: np.ndarray
    joint_names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        breaks = np.asarray(self.breakpoints, dtype=float)
        coeffs = np.asarray(self.coefficients, dtype=float)
        if coeffs.ndim != 3:
            raise ValueError(
                f"coefficients must have shape (pieces, order, dof), got {coeffs.shape}")
        if coeffs.shape[0] < 1:
            raise ValueError("a trajectory needs at least one piece")
        if breaks.shape != (coeffs.shape[0] + 1,):
            raise ValueError(
                f"{breaks.shape[0]} breakpoints do not match {coeffs.shape[0]} pieces"
            )
        if not np.all(np.diff(breaks) >= 0.0):
            raise ValueError("breakpoints must be non-decreasing")
        harmonic = self.harmonic
        if harmonic is None:
            harmonic = np.zeros((coeffs.shape[0], 3, coeffs.shape[2]))
        harmonic = np.asarray(harmonic, dtype=float)
        if harmonic.shape != (coeffs.shape[0], 3, coeffs.shape[2]):
            raise ValueError(f"harmonic shape {harmonic.shape} does not match {coeffs.shape}")
        names = tuple(self.joint_names)
        if names and len(names) != coeffs.shape[2]:
            raise ValueError(f"{len(names)} joint names for {coeffs.shape[2]} joints")
        object.__setattr__(self, "breakpoints", breaks)
        object.__setattr__(self, "coefficients", coeffs)
        object.__setattr__(self, "harmonic", harmonic)
        object.__setattr__(self, "joint_names", names)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_proto(cls, message, joint_names: Sequence[str] = ()) -> Trajectory:
        """Build from an ``isochron.v1.PiecewiseTrajectory`` message.

        Joints may carry coefficient lists of different lengths: the shorter are zero-padded.
        """
        pieces = list(message.pieces)
        if not pieces:
            raise ValueError("the trajectory has no pieces")
        dof = len(pieces[0].joints)
        if any(len(p.joints) != dof for p in pieces):
            raise ValueError("pieces have different joint counts")
        order = max(1, max(len(j.coefficients) for p in pieces for j in p.joints))
        coeffs = np.zeros((len(pieces), order, dof))
        harmonic = np.zeros((len(pieces), 3, dof))
        for i, piece in enumerate(pieces):
            for j, poly in enumerate(piece.joints):
                c = list(poly.coefficients)
                coeffs[i, : len(c), j] = c
                harmonic[i, :, j] = (poly.sine, poly.cosine, poly.angular_frequency)
        return cls(np.array(message.breakpoints, dtype=float), coeffs, harmonic,
                   tuple(joint_names))

    # ------------------------------------------------------------------ properties
    @property
    def dof(self) -> int:
        """Number of joints."""
        return int(self.coefficients.shape[2])

    @property
    def pieces(self) -> int:
        """Number of pieces."""
        return int(self.coefficients.shape[0])

    @property
    def duration(self) -> float:
        """Duration in s."""
        return float(self.breakpoints[-1] - self.breakpoints[0])

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, t: np.ndarray | float, derivative: int = 0) -> np.ndarray:
        """The ``derivative``-th time derivative at times ``t``.

        Parameters
        ----------
        t : array_like, shape (m,), or scalar, in s
        derivative : int
            0 position (rad), 1 velocity (rad/s), 2 acceleration (rad/s^2), 3 jerk (rad/s^3)...

        Returns
        -------
        ndarray, shape (m, dof), or (dof,) for a scalar ``t``
        """
        if derivative < 0:
            raise ValueError("derivative must be >= 0")
        scalar = np.ndim(t) == 0
        t = np.atleast_1d(np.asarray(t, dtype=float))
        t0, t1 = self.breakpoints[0], self.breakpoints[-1]
        inside = (t >= t0) & (t <= t1)
        tc = np.clip(t, t0, t1)
        idx = np.clip(np.searchsorted(self.breakpoints, tc, side="right") - 1, 0, self.pieces - 1)
        tau = (tc - self.breakpoints[idx])[:, None]  # (m, 1)
        coeffs = self.coefficients[idx]  # (m, k, dof)
        out = np.zeros((t.shape[0], self.dof))
        for k in range(coeffs.shape[1] - 1, derivative - 1, -1):  # Horner
            out = out * tau + coeffs[:, k, :] * (factorial(k) / factorial(k - derivative))
        if np.any(self.harmonic[:, :2, :]):
            h = self.harmonic[idx]  # (m, 3, dof)
            amp_s, amp_c, w = h[:, 0, :], h[:, 1, :], h[:, 2, :]
            # d^n/dtau^n sin(w tau) = w^n sin(w tau + n pi / 2); the same for cos.
            phase = w * tau + derivative * np.pi / 2.0
            out = out + w**derivative * (amp_s * np.sin(phase) + amp_c * np.cos(phase))
        if derivative > 0:
            out[~inside] = 0.0
        return out[0] if scalar else out

    def positions(self, t):
        """Positions in rad, shape (m, dof)."""
        return self.evaluate(t, 0)

    def velocities(self, t):
        """Velocities in rad/s, shape (m, dof)."""
        return self.evaluate(t, 1)

    def accelerations(self, t):
        """Accelerations in rad/s^2, shape (m, dof)."""
        return self.evaluate(t, 2)

    def jerks(self, t):
        """Jerks in rad/s^3, shape (m, dof)."""
        return self.evaluate(t, 3)

    def sample_times(self, period: float) -> np.ndarray:
        """Times ``0, T, 2T, ...`` (s), the end time always included as the last one.

        The service's ``Sample`` rule: a last regular sample closer than ``period * 1e-6`` to
        the end is replaced by the end.

        Returns
        -------
        ndarray, shape (m,)
        """
        if not (period > 0.0 and np.isfinite(period)):
            raise ValueError(f"sample period must be positive and finite, got {period}")
        n = int(np.floor(self.duration / period + 1e-9))
        times = self.breakpoints[0] + period * np.arange(n + 1)
        end = self.breakpoints[-1]
        if end - times[-1] > period * 1e-6:
            times = np.append(times, end)
        else:
            times[-1] = end
        return times

    def sample(self, period: float) -> Samples:
        """Sample at a controller period, as the service's ``Sample`` stream does."""
        times = self.sample_times(period)
        return Samples(
            joint_names=self.joint_names,
            times=times,
            positions=self.evaluate(times, 0),
            velocities=self.evaluate(times, 1),
            accelerations=self.evaluate(times, 2),
        )


@dataclass(frozen=True)
class Samples:
    """Dense samples of one trajectory.

    Attributes
    ----------
    joint_names : tuple of str
    times : ndarray, shape (m,), s from the start
    positions, velocities, accelerations : ndarray, shape (m, dof), rad, rad/s, rad/s^2
    """

    joint_names: tuple[str, ...]
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray

    def __len__(self) -> int:
        return int(self.times.shape[0])

    def to_csv(self, path_or_file) -> None:
        """Write ``t, <joint>_pos..., <joint>_vel..., <joint>_acc...`` as CSV (SI units)."""
        header = ["time_s"]
        header += [f"{n}_position" for n in self.joint_names]
        header += [f"{n}_velocity" for n in self.joint_names]
        header += [f"{n}_acceleration" for n in self.joint_names]
        data = np.column_stack([self.times, self.positions, self.velocities, self.accelerations])
        np.savetxt(path_or_file, data, delimiter=",", header=",".join(header), comments="",
                   fmt="%.17g")
