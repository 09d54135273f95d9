"""Forward kinematics and frame Jacobians for a whole array of configurations at once.

The lecture's §5 deviation check and the Cartesian pipeline evaluate x = f(q) and J(q) at
thousands of joint samples; one Pinocchio call per sample costs a Python round trip each.
:class:`BatchedKinematics` is built once from a Pinocchio model (joint placements
``model.jointPlacements``, joint types and axes, frame placements) and evaluates the chain of
one frame for m samples with numpy, vectorised over the samples (a loop over the joints of
the chain only).

Coordinates
-----------
The input is one value per joint *velocity* coordinate (``model.nv`` columns): the plain
angle (rad) of a revolute or continuous joint, the displacement (m) of a prismatic one.
Pinocchio's continuous joints (``RUBX``/``RUBY``/``RUBZ``, unbounded unaligned: nq = 2,
nv = 1, configuration (cos θ, sin θ)) therefore take θ here; :func:`pinocchio_configuration`
gives Pinocchio's own vector when one is needed. A mimic joint (Pinocchio ``JointModelMimic``)
has no column: it moves by ``scaling · q[leader] + offset`` and its Jacobian column is added,
times ``scaling``, to the leader's.

Method (exact, no approximation)
--------------------------------
Every moving joint is rotated internally so that its axis is its local z: with Q_i a fixed
rotation taking e_z to the joint axis a_i, the joint motion is Q_i Rz(θ) Q_iᵀ (revolute) or
Q_i Tz(d) Q_iᵀ (prismatic), and Q_iᵀ is folded into the constant placements of the joint's
children and frames. Per joint of the chain, for all samples at once::

    R⁻ = R_parent C_R,   p⁻ = p_parent + R_parent C_p          (C = Q_parentᵀ M_i Q_i)
    revolute:  R_i = R⁻ Rz(θ) (two columns mixed by cos θ, sin θ),  p_i = p⁻
    prismatic: R_i = R⁻,  p_i = p⁻ + d · R⁻ e_z
    world axis w_i = R_i e_z

The frame's pose is (R, p) of its parent joint times the folded frame placement. Jacobian in
Pinocchio's LOCAL_WORLD_ALIGNED convention (linear rows first: velocity of the frame origin,
then angular velocity, both in world axes): column of joint i = [w_i × (p_f − p_i); w_i]
(revolute) or [w_i; 0] (prismatic).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

_REVOLUTE = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2,
             "JointModelRUBX": 0, "JointModelRUBY": 1, "JointModelRUBZ": 2,
             "JointModelRevoluteUnaligned": -1, "JointModelRevoluteUnboundedUnaligned": -1}
_PRISMATIC = {"JointModelPX": 0, "JointModelPY": 1, "JointModelPZ": 2,
              "JointModelPrismaticUnaligned": -1}
_UNBOUNDED = {"JointModelRUBX", "JointModelRUBY", "JointModelRUBZ",
              "JointModelRevoluteUnboundedUnaligned"}
# Q for an aligned axis: a permutation (exact), Q e_z = e_axis, det = +1
_PERM = {
    0: np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
    1: np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]),
    2: np.eye(3),
}


class UnsupportedJointError(ValueError):
    """A Pinocchio joint type the batched kinematics does not model (message names it)."""


def _z_to(axis: np.ndarray) -> np.ndarray:
    """A rotation Q with Q e_z = axis (unit)."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    z = np.array([0.0, 0.0, 1.0])
    c = float(a @ z)
    if c > 1.0 - 1e-15:
        return np.eye(3)
    if c < -1.0 + 1e-15:
        return np.diag([1.0, -1.0, -1.0])  # rotation by π about x
    v = np.cross(z, a)
    k = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + k + k @ k / (1.0 + c)


@dataclass(frozen=True)
class _Joint:
    """One moving joint of the model, in internal (axis = local z) form."""

    index: int  # Pinocchio joint index
    parent: int  # Pinocchio index of the parent joint (0 = universe)
    rot: np.ndarray | None  # C_R (3, 3), None if the identity
    trans: np.ndarray  # C_p (3,)
    revolute: bool
    column: int  # input column (the leader's for a mimic joint)
    scaling: float  # 1 for an ordinary joint
    offset: float  # 0 for an ordinary joint
    q_back: np.ndarray  # Q_iᵀ, folded into the children's placements


@dataclass(frozen=True)
class _Chain:
    joints: tuple[_Joint, ...]  # root first
    frame_rot: np.ndarray  # folded frame placement rotation (3, 3)
    frame_trans: np.ndarray  # (3,)
    columns: np.ndarray  # (k,) input column of each joint
    prismatic: np.ndarray  # (k,) bool
    scaling: np.ndarray  # (k,)
    all_revolute: bool
    scaled: bool
    unique_columns: bool
    identity_columns: bool


class BatchedKinematics:
    """Vectorised FK and LOCAL_WORLD_ALIGNED frame Jacobians of one Pinocchio model.

    Parameters
    ----------
    model : pinocchio.Model
        Kinematic tree of revolute (any axis, bounded or continuous), prismatic (any axis)
        and mimic joints; fixed joints are already merged into frames by Pinocchio.

    Attributes
    ----------
    nv : int
        Input columns (model.nv).

    Methods
    -------
    fk(qs, frame_id) -> (positions (m, 3), rotations (m, 3, 3))
    fk_jacobian(qs, frame_id) -> (positions (m, 3), rotations (m, 3, 3), J (m, 6, nv))
    """

    def __init__(self, model: pin.Model) -> None:
        self.nv = int(model.nv)
        self._model = model
        qs_back: dict[int, np.ndarray] = {0: np.eye(3)}
        joints: dict[int, _Joint] = {}
        for i in range(1, model.njoints):
            jm = model.joints[i]
            kind = jm.shortname()
            scaling, offset = 1.0, 0.0
            column = int(jm.idx_v)
            if kind == "JointModelMimic":
                ex = jm.extract()
                scaling, offset = float(ex.scaling), float(ex.offset)
            # the motion subspace S (6,) at the neutral configuration gives the axis and type
            jd = jm.createData()
            jm.calc(jd, pin.neutral(model))
            s = np.array(jd.S, dtype=float).reshape(6)
            if kind == "JointModelMimic":
                if scaling == 0.0:
                    raise UnsupportedJointError(f"mimic joint {model.names[i]!r} has multiplier 0")
                s = s / scaling
            lin, ang = s[:3], s[3:]
            if kind in _REVOLUTE or (kind == "JointModelMimic" and np.linalg.norm(lin) == 0.0):
                revolute, axis = True, ang
                aligned = _REVOLUTE.get(kind, -1)
            elif kind in _PRISMATIC or (kind == "JointModelMimic" and np.linalg.norm(ang) == 0.0):
                revolute, axis = False, lin
                aligned = _PRISMATIC.get(kind, -1)
            else:
                raise UnsupportedJointError(
                    f"joint {model.names[i]!r} has Pinocchio type {kind}; supported: revolute, "
                    "prismatic, continuous and mimic joints with one degree of freedom")
            if jm.nv != 1 and kind != "JointModelMimic":
                raise UnsupportedJointError(f"joint {model.names[i]!r} has nv = {jm.nv}")
            q_i = _PERM[aligned] if aligned >= 0 else _z_to(axis)
            parent = int(model.parents[i])
            place = model.jointPlacements[i]
            back = qs_back[parent]
            c_rot = back @ np.array(place.rotation) @ q_i
            c_trans = back @ np.array(place.translation)
            if np.array_equal(c_rot, np.eye(3)):
                c_rot = None
            qs_back[i] = q_i.T
            joints[i] = _Joint(i, parent, c_rot, c_trans, revolute, column, scaling, offset,
                               q_i.T)
        self._joints = joints
        self._qs_back = qs_back
        self._chains: dict[int, _Chain] = {}

    # ------------------------------------------------------------------ structure
    def chain(self, frame_id: int) -> _Chain:
        """The joints from the root to ``frame_id``'s parent joint (cached per frame)."""
        ch = self._chains.get(frame_id)
        if ch is not None:
            return ch
        model = self._model
        fr = model.frames[frame_id]
        j = int(fr.parentJoint)
        support = []
        while j > 0:
            support.append(self._joints[j])
            j = int(model.parents[j])
        support.reverse()
        back = self._qs_back[int(fr.parentJoint)]
        cols = np.array([jt.column for jt in support], dtype=int)
        pris = np.array([not jt.revolute for jt in support], dtype=bool)
        scal = np.array([jt.scaling for jt in support], dtype=float)
        ch = _Chain(tuple(support), back @ np.array(fr.placement.rotation),
                    back @ np.array(fr.placement.translation), cols, pris, scal,
                    not pris.any(), bool(np.any(scal != 1.0)), len(set(cols)) == len(cols),
                    cols.tolist() == list(range(self.nv)))
        self._chains[frame_id] = ch
        return ch

    def chain_columns(self, frame_id: int) -> tuple[int, ...]:
        """Input columns that move ``frame_id`` (sorted, each once)."""
        return tuple(sorted({j.column for j in self.chain(frame_id).joints}))

    # ------------------------------------------------------------------ evaluation
    def _check(self, qs) -> np.ndarray:
        qs = np.asarray(qs, dtype=float)
        if qs.ndim != 2 or qs.shape[1] != self.nv:
            raise ValueError(f"joint samples have shape {qs.shape}, expected (m, {self.nv})")
        return qs

    def _run(self, qs: np.ndarray, frame_id: int, want_jac: bool):
        # Samples last: R[a, b, :] and p[a, :] are contiguous length-m vectors, so every
        # operation below is a handful of full-length numpy kernels per joint.
        ch = self.chain(frame_id)
        m = qs.shape[0]
        qt = qs.T
        eye = np.zeros((3, 3, m))
        eye[0, 0] = eye[1, 1] = eye[2, 2] = 1.0
        frames = {0: (eye, np.zeros((3, m)))}
        k = len(ch.joints)
        if want_jac:
            origins = np.empty((k, 3, m))
            axes = np.empty((k, 3, m))
        for n, jt in enumerate(ch.joints):
            r_par, p_par = frames[jt.parent]
            p = p_par + np.matmul(jt.trans, r_par)  # p_par + R_par C_p
            r = r_par if jt.rot is None else np.matmul(jt.rot.T, r_par)  # R_par C_R
            val = qt[jt.column]
            if jt.scaling != 1.0 or jt.offset != 0.0:
                val = jt.scaling * val + jt.offset
            if jt.revolute:  # R⁻ Rz(θ): columns 0 and 1 mixed
                c, s = np.cos(val), np.sin(val)
                col0, col1 = r[:, 0], r[:, 1]
                r_new = np.empty((3, 3, m))
                np.multiply(c, col0, out=r_new[:, 0])
                r_new[:, 0] += s * col1
                np.multiply(c, col1, out=r_new[:, 1])
                r_new[:, 1] -= s * col0
                r_new[:, 2] = r[:, 2]
                r = r_new
            else:
                p = p + val * r[:, 2]
            frames[jt.index] = (r, p)
            if want_jac:
                origins[n] = p
                axes[n] = r[:, 2]
        last = ch.joints[-1].index if ch.joints else 0
        r_j, p_j = frames[last]
        pos_f = p_j + np.matmul(ch.frame_trans, r_j)
        rot_f = np.matmul(ch.frame_rot.T, r_j)
        pos_out = np.ascontiguousarray(pos_f.T)
        rot_out = np.ascontiguousarray(rot_f.transpose(2, 0, 1))
        if not want_jac:
            return pos_out, rot_out
        if not ch.joints:
            return pos_out, rot_out, np.zeros((m, 6, self.nv))
        w = axes  # (k, 3, m): all joints of the chain at once
        d = np.subtract(pos_f[None], origins, out=origins)
        block = np.empty((6, k, m))
        block[0] = w[:, 1] * d[:, 2] - w[:, 2] * d[:, 1]
        block[1] = w[:, 2] * d[:, 0] - w[:, 0] * d[:, 2]
        block[2] = w[:, 0] * d[:, 1] - w[:, 1] * d[:, 0]
        block[3:] = w.transpose(1, 0, 2)
        if not ch.all_revolute:
            block[:3, ch.prismatic] = w[ch.prismatic].transpose(1, 0, 2)
            block[3:, ch.prismatic] = 0.0
        if ch.scaled:
            block *= ch.scaling[None, :, None]
        if ch.identity_columns:  # the chain moves every column, in order
            return pos_out, rot_out, np.ascontiguousarray(block.transpose(2, 0, 1))
        jac = np.zeros((6, self.nv, m))
        if ch.unique_columns:
            jac[:, ch.columns] = block
        else:  # a mimic joint and its leader on the same chain: their columns add up
            for k, col in enumerate(ch.columns):
                jac[:, col] += block[:, k]
        return pos_out, rot_out, np.ascontiguousarray(jac.transpose(2, 0, 1))

    def fk(self, qs, frame_id: int):
        """Pose of frame ``frame_id`` for every row of qs (m, nv): (m, 3) m, (m, 3, 3)."""
        return self._run(self._check(qs), frame_id, want_jac=False)

    def fk_jacobian(self, qs, frame_id: int):
        """Pose and LOCAL_WORLD_ALIGNED Jacobian (m, 6, nv) in one pass."""
        return self._run(self._check(qs), frame_id, want_jac=True)


def unbounded_columns(model: pin.Model) -> tuple[int, ...]:
    """Input columns of Pinocchio's continuous joints (nq = 2: cos θ, sin θ)."""
    return tuple(int(model.joints[i].idx_v) for i in range(1, model.njoints)
                 if model.joints[i].shortname() in _UNBOUNDED)


def pinocchio_configuration(model: pin.Model, qs) -> np.ndarray:
    """Pinocchio's configuration vectors (m, nq) for angle/displacement rows qs (m, nv).

    Continuous joints take (cos θ, sin θ); every other joint its value; mimic joints have no
    coordinate of their own. A single row (nv,) gives a single vector (nq,).
    """
    qs = np.asarray(qs, dtype=float)
    single = qs.ndim == 1
    qs = np.atleast_2d(qs)
    out = np.empty((qs.shape[0], model.nq))
    for i in range(1, model.njoints):
        jm = model.joints[i]
        if jm.shortname() == "JointModelMimic" or jm.nq == 0:
            continue
        v = qs[:, jm.idx_v]
        if jm.shortname() in _UNBOUNDED:
            out[:, jm.idx_q] = np.cos(v)
            out[:, jm.idx_q + 1] = np.sin(v)
        else:
            out[:, jm.idx_q] = v
    return out[0] if single else out


class ConfigurationMap:
    """Fast map from one value per velocity coordinate (nv,) to Pinocchio's q (nq,).

    ``identity`` is True when the two coincide (no continuous joint): then ``__call__``
    returns its argument unchanged.
    """

    def __init__(self, model: pin.Model) -> None:
        plain_q, plain_v, rub_q, rub_v = [], [], [], []
        for i in range(1, model.njoints):
            jm = model.joints[i]
            if jm.nq == 0 or jm.shortname() == "JointModelMimic":
                continue
            if jm.shortname() in _UNBOUNDED:
                rub_q.append(jm.idx_q)
                rub_v.append(jm.idx_v)
            else:
                plain_q.append(jm.idx_q)
                plain_v.append(jm.idx_v)
        self.nq = int(model.nq)
        self._plain_q = np.array(plain_q, dtype=int)
        self._plain_v = np.array(plain_v, dtype=int)
        self._rub_q = np.array(rub_q, dtype=int)
        self._rub_v = np.array(rub_v, dtype=int)
        self.identity = not rub_q and plain_q == plain_v == list(range(self.nq))

    def __call__(self, v: np.ndarray) -> np.ndarray:
        if self.identity:
            return v
        out = np.empty(self.nq)
        out[self._plain_q] = v[self._plain_v]
        ang = v[self._rub_v]
        out[self._rub_q] = np.cos(ang)
        out[self._rub_q + 1] = np.sin(ang)
        return out
