"""Protobuf wire bytes built with numpy, for the messages too large to build field by field.

- :func:`encode_trajectory_bytes`: a ``PiecewiseTrajectory`` (breakpoints, one ``Piece`` per
  piece with one ``Polynomial`` per joint);
- :func:`encode_sample_points`: the ``points`` of a ``SampleResponse`` chunk;
- :func:`joint_check_bytes`, :func:`diagnostic_bytes`, :func:`duration_bytes`: the small
  messages of every ``MethodResult``, written directly (a Plan has dozens of them; building
  each as a message and copying it into its parent cost more than the solve of a linear
  interpolant);
- :func:`varint`, :func:`field`: one varint, one length-delimited field, for the callers
  that put such bytes into a parent message.

Each gives the bytes the protobuf library writes for the same message (tested in
``tests/service/test_convert.py``), without a Python loop over pieces or samples.
"""

from __future__ import annotations

import functools
import math
import struct

import numpy as np

from solvers.trajectory import Trajectory

_ZERO8 = bytes(8)
_UINT64 = (1 << 64) - 1
_ONE_BYTE = [bytes((i,)) for i in range(128)]  # the varints below 128
_FOUR_DOUBLES = struct.Struct("<4d").pack
#: a LimitCheck within a finite limit: limit, peak, ok, time_of_peak (each tag, then value)
_WITHIN = struct.Struct("<BdBdBBBd").pack


def encode_trajectory_bytes(traj: Trajectory) -> bytes:
    """Wire bytes of the PiecewiseTrajectory of ``traj``, built with numpy.

    The same bytes the protobuf library writes for ``breakpoints`` (from 0) and one
    ``Piece`` per piece with one ``Polynomial`` per joint (coefficients lowest order first;
    sine, cosine, angular_frequency when non-zero) -- tested -- without building thousands
    of messages one by one.
    """
    breaks = np.ascontiguousarray(traj.breaks - traj.breaks[0], dtype="<f8")
    n, k, dof = traj.poly.shape
    head = b"\x0a" + varint(8 * (n + 1)) + breaks.tobytes()
    if traj.harmonic is None:
        # every piece is the same bytes around its coefficients: a template row, then the
        # coefficients written through a float view of their slots
        row, at = _piece_template(k, dof)
        out = np.empty((n, len(row)), dtype=np.uint8)
        out[:] = row
        slots = out[:, at:].reshape(n, dof, -1)[:, :, -8 * k:]
        slots.view("<f8")[...] = np.transpose(traj.poly, (0, 2, 1))
        return head + out.tobytes()
    coeffs = np.ascontiguousarray(np.transpose(traj.poly, (0, 2, 1)), dtype="<f8")  # (n,dof,k)
    return head + _harmonic_pieces(coeffs, np.transpose(traj.harmonic, (0, 2, 1)),
                                   varint(8 * k))


@functools.lru_cache(maxsize=64)
def _piece_template(k: int, dof: int) -> tuple[np.ndarray, int]:
    """One ``Piece`` field of ``dof`` Polynomials of ``k`` coefficients, the coefficients
    zero, and where its first Polynomial field starts."""
    clen = varint(8 * k)
    body = 1 + len(clen) + 8 * k  # one Polynomial: coefficients only (packed)
    joint = b"\x0a" + varint(body) + b"\x0a" + clen + bytes(8 * k)  # Piece.joints
    head = b"\x12" + varint(dof * len(joint))  # PiecewiseTrajectory.pieces
    return np.frombuffer(head + joint * dof, dtype=np.uint8), len(head)


def _harmonic_pieces(coeffs: np.ndarray, harm: np.ndarray, clen: bytes) -> bytes:
    """The ``Piece`` fields of a trajectory with harmonic terms, built with numpy: every
    Polynomial is its coefficients plus the sine, cosine and angular_frequency fields that
    are non-zero (or -0.0), so lengths vary; each part is written in a fixed slot of a
    byte table with a mask of the bytes that are there, and the table read row by row
    through the mask. coeffs (n, dof, k), harm (n, dof, 3)."""
    n, dof, k = coeffs.shape
    harm = np.ascontiguousarray(harm, dtype="<f8")
    present = (harm != 0.0) | np.signbit(harm)  # (n, dof, 3)
    fixed = 1 + len(clen) + 8 * k  # Polynomial.coefficients, packed
    body = fixed + 9 * present.sum(axis=2).ravel()  # (n * dof,)
    blen_b, blen_l = _varints(body)
    # one joint: tag, its length (varint slots), coefficients, then three optional doubles
    width = 1 + 10 + fixed + 27
    cells = np.zeros((n * dof, width), dtype=np.uint8)
    mask = np.zeros((n * dof, width), dtype=bool)
    cells[:, 0] = 0x0A  # Piece.joints
    cells[:, 1:11] = blen_b
    mask[:, 0] = True
    mask[:, 1:11] = np.arange(10) < blen_l[:, None]
    at = 11
    cells[:, at] = 0x0A  # Polynomial.coefficients
    cells[:, at + 1:at + 1 + len(clen)] = np.frombuffer(clen, dtype=np.uint8)
    cells[:, at + 1 + len(clen):at + fixed] = coeffs.view(np.uint8).reshape(n * dof, 8 * k)
    mask[:, at:at + fixed] = True
    at += fixed
    raw = harm.view(np.uint8).reshape(n * dof, 3, 8)
    for f, tag in enumerate((0x11, 0x19, 0x21)):  # sine, cosine, angular_frequency
        cells[:, at] = tag
        cells[:, at + 1:at + 9] = raw[:, f]
        mask[:, at:at + 9] = present.reshape(n * dof, 3)[:, f:f + 1]
        at += 9
    joint_len = (1 + blen_l + body).reshape(n, dof).sum(axis=1)  # one piece's body
    plen_b, plen_l = _varints(joint_len)
    head = np.zeros((n, 11), dtype=np.uint8)
    head[:, 0] = 0x12  # PiecewiseTrajectory.pieces
    head[:, 1:] = plen_b
    head_mask = np.concatenate([np.ones((n, 1), bool), np.arange(10) < plen_l[:, None]],
                               axis=1)
    table = np.concatenate([head, cells.reshape(n, dof * width)], axis=1)
    keep = np.concatenate([head_mask, mask.reshape(n, dof * width)], axis=1)
    return table[keep].tobytes()


def field(tag: bytes, body: bytes) -> bytes:
    """A length-delimited field: its tag byte(s), the body's length, the body."""
    return tag + varint(len(body)) + body


def duration_bytes(nanoseconds: int) -> bytes:
    """A ``google.protobuf.Duration`` of a count of nanoseconds: seconds and nanos of the
    same sign, each omitted when zero, a negative one as a ten-byte varint (as the library
    writes them)."""
    n = int(nanoseconds)
    seconds, nanos = divmod(abs(n), 1_000_000_000)
    if n < 0:
        seconds, nanos = -seconds, -nanos
    return (b"\x08" + varint(seconds & _UINT64) if seconds else b"") + (
        b"\x10" + varint(nanos & _UINT64) if nanos else b"")


def _limit_check(check) -> bytes:
    """A ``LimitCheck``: every field that is not zero (a -0.0 double travels), the limit 0
    when the quantity is not limited (an infinite limit). Most checks of a Plan are within a
    finite limit, with a peak and its time: those are one ``struct`` pack."""
    limit, peak, when = float(check.limit), check.peak, check.time_of_peak
    if not math.isfinite(limit):
        limit = 0.0
    excess, ok, unbounded = check.worst_excess, check.ok, check.unbounded
    if ok and limit and peak and when and not unbounded and excess == 0.0 \
            and math.copysign(1.0, excess) > 0:  # no excess (+0.0: not written)
        return _WITHIN(0x09, limit, 0x11, peak, 0x18, 1, 0x29, when)
    raw = _FOUR_DOUBLES(limit, peak, excess, when)
    lim, peak, excess, when = raw[:8], raw[8:16], raw[16:24], raw[24:]
    return b"".join((
        b"\x09" + lim if lim != _ZERO8 else b"", b"\x11" + peak if peak != _ZERO8 else b"",
        b"\x18\x01" if ok else b"", b"\x21" + excess if excess != _ZERO8 else b"",
        b"\x29" + when if when != _ZERO8 else b"", b"\x30\x01" if unbounded else b""))


def joint_check_bytes(name: str, check) -> bytes:
    """A ``JointCheck``: the joint's name and its velocity, acceleration and jerk checks
    (each present, also when all its fields are zero). ``check``: a
    :class:`solvers.checks.JointCheck`."""
    v, a, j = (_limit_check(check.velocity), _limit_check(check.acceleration),
               _limit_check(check.jerk))
    # a LimitCheck is at most 40 bytes: its length is one byte
    named = _name_field(name) if len(name) <= 64 else string_field(b"\x0a", name)
    return b"".join((named, b"\x12", _ONE_BYTE[len(v)], v, b"\x1a",
                     _ONE_BYTE[len(a)], a, b"\x22", _ONE_BYTE[len(j)], j))


@functools.lru_cache(maxsize=1024)
def _name_field(name: str) -> bytes:
    """The joint_name field of a JointCheck: the same names recur in every result (only
    short names are kept, so a request's names cannot fill memory)."""
    return string_field(b"\x0a", name)


def string_field(tag: bytes, value: str) -> bytes:
    """A string field (UTF-8), omitted when empty."""
    return field(tag, value.encode()) if value else b""


def number_field(tag: bytes, value: int) -> bytes:
    """A varint field (an enum, a bool, a non-negative int), omitted when zero."""
    return tag + varint(value) if value else b""


@functools.lru_cache(maxsize=1024)
def _named(name: str, unit: str) -> bytes:
    """A Diagnostic's name and unit fields (the same few names recur in every Plan)."""
    return string_field(b"\x0a", name) + string_field(b"\x12", unit)


def diagnostic_bytes(name: str, unit: str, values: np.ndarray | None, text: str) -> bytes:
    """A ``Diagnostic``: name, unit, the values (float64, packed; a matrix row-major with
    its ``shape``, ndim >= 2) and text, each omitted when empty. ``values`` None: none."""
    out = _named(name, unit)
    if values is not None:
        if values.size:
            out += field(b"\x1a", np.ascontiguousarray(values, dtype="<f8").tobytes())
        if values.ndim >= 2:
            out += field(b"\x22", b"".join(varint(int(d)) for d in values.shape))
    return out + string_field(b"\x2a", text)


def varint(n: int) -> bytes:
    """The protobuf varint of a non-negative int."""
    if n < 128:
        return _ONE_BYTE[n]
    if n < 16384:  # most lengths of a Plan's fields
        return bytes((n & 0x7F | 0x80, n >> 7))
    out = bytearray()
    while True:
        low = n & 0x7F
        n >>= 7
        if n:
            out.append(low | 0x80)
        else:
            out.append(low)
            return bytes(out)


def _varints(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Protobuf varints of non-negative ints: bytes (m, 10) uint8 and their lengths (m,)."""
    v = np.asarray(values, dtype=np.uint64)
    lengths = np.ones(v.shape[0], dtype=np.int64)
    rest = v >> np.uint64(7)
    while np.any(rest):
        lengths += rest > 0
        rest = rest >> np.uint64(7)
    out = np.zeros((v.shape[0], 10), dtype=np.uint8)
    rest = v.copy()
    for k in range(int(lengths.max(initial=1))):
        low = (rest & np.uint64(0x7F)).astype(np.uint8)
        rest = rest >> np.uint64(7)
        out[:, k] = low | np.where(k < lengths - 1, 0x80, 0).astype(np.uint8)
    return out, lengths


def _put(out: np.ndarray, at: np.ndarray, data: np.ndarray, lengths: np.ndarray) -> None:
    """Write ``data[i, :lengths[i]]`` at ``out[at[i]:]`` for every row i."""
    for k in range(int(lengths.max(initial=0))):
        sel = lengths > k
        out[at[sel] + k] = data[sel, k]


def encode_sample_points(times_ns, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> bytes:
    """Wire bytes of ``SampleResponse.points`` (field 2) for m samples, built with numpy.

    The same bytes the protobuf library writes for ``TrajectoryPoint(positions=q[i],
    velocities=v[i], accelerations=a[i], time_from_start=times_ns[i])`` (tested), without a
    Python loop over the samples; merge them into a chunk with ``MergeFromString``.
    Shapes: q, v, a (m, dof); times_ns: m non-negative ints (ns from the start).
    """
    m, dof = q.shape
    if m == 0:
        return b""
    length = varint(8 * dof)
    h = 1 + len(length)
    width = h + 8 * dof
    fixed = np.empty((m, 3 * width), dtype=np.uint8)
    for k, (tag, values) in enumerate(((0x0A, q), (0x12, v), (0x1A, a))):
        base = k * width
        fixed[:, base] = tag
        fixed[:, base + 1:base + h] = np.frombuffer(length, dtype=np.uint8)
        fixed[:, base + h:base + width] = np.ascontiguousarray(
            values, dtype="<f8").view(np.uint8).reshape(m, 8 * dof)
    ns = np.asarray(times_ns, dtype=np.int64)
    seconds, nanos = np.divmod(ns, 1_000_000_000)
    sec_b, sec_l = _varints(seconds)
    ns_b, ns_l = _varints(nanos)
    has_s, has_n = seconds > 0, nanos > 0
    dlen = has_s * (1 + sec_l) + has_n * (1 + ns_l)  # <= 17: a one-byte varint
    plen = 3 * width + 2 + dlen
    pl_b, pl_l = _varints(plen)
    total = 1 + pl_l + plen
    start = np.concatenate([[0], np.cumsum(total)[:-1]])
    out = np.empty(int(total.sum()), dtype=np.uint8)
    out[start] = 0x12  # SampleResponse.points
    _put(out, start + 1, pl_b, pl_l)
    body = start + 1 + pl_l
    out[body[:, None] + np.arange(3 * width)] = fixed
    at = body + 3 * width
    out[at] = 0x22  # TrajectoryPoint.time_from_start
    out[at + 1] = dlen
    at = at + 2
    out[at[has_s]] = 0x08  # Duration.seconds
    _put(out, at[has_s] + 1, sec_b[has_s], sec_l[has_s])
    at = at + has_s * (1 + sec_l)
    out[at[has_n]] = 0x10  # Duration.nanos
    _put(out, at[has_n] + 1, ns_b[has_n], ns_l[has_n])
    return out.tobytes()
