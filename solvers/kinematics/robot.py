"""Robot kinematic model: forward kinematics, Jacobians, planning groups, singularity measures.

The lecture's §1 pipeline needs the direct geometric model x = f(q) of the robot (for the
dense deviation check of §5) and its Jacobian J(q) = ∂f/∂q (eq. 1–2, q̇ = J⁻¹(q) ẋ). Both come
from Pinocchio (one sample) or :mod:`solvers.kinematics.batched` (arrays of samples).

One immutable :class:`RobotModel` per robot per process (Pinocchio's Model); the one-sample
computations and the small batches use a scratch ``pinocchio.Data`` of their own thread, so
there is no shared mutable state and models can be used from several threads.

Coordinates
-----------
``q`` has one value per joint of :attr:`RobotModel.joints`, in rad (revolute, continuous) or
m (prismatic). A continuous joint takes the plain angle as the caller sends it (no wrap, no
position limit); Pinocchio's (cos θ, sin θ) form never leaves this package. Mimic joints
(:attr:`RobotModel.mimic_joints`) have no coordinate: they follow their leader,
q = multiplier · q_leader + offset.

Planning groups
---------------
:meth:`RobotModel.planning_group` gives the model of a subset of the joints: the others are
held at given positions (default: their neutral position, 0 moved inside the limits), mimic
joints with their leader. It is an ordinary RobotModel (dof = the planning joints), so every
solver works on it unchanged; :meth:`RobotModel.held_joints` says what is held and where.

Task space
----------
``task_mask``: indices into the 6 rows of the Jacobian ``[x, y, z, rx, ry, rz]`` (world axes)
that the robot controls. The 2-DOF planar arm controls ``[x, y]``, the SCARA ``[x, y, z, rz]``,
6- and 7-DOF arms all six. Otherwise it is chosen from the generic Jacobian rank: rows are
added greedily in the order x, y, z, rx, ry, rz while they raise the rank (position first).
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from solvers.kinematics.batched import BatchedKinematics, ConfigurationMap
from solvers.kinematics.branches import BranchIndicator, branch_signs, group_indicators
from solvers.kinematics.errors import FrameError, UrdfError
from solvers.kinematics.groups import HeldJoint, held_joints, resolve_group

TASK_AXES: tuple[str, ...] = ("x", "y", "z", "rx", "ry", "rz")
_GROUP_CACHE_SIZE = 16
#: up to this many samples, fk_many / fk_jacobians call Pinocchio once per sample (about
#: 5 us each) rather than the batched kernels (about 100 us whatever the count, a few numpy
#: operations per joint): the knot search's IK and window checks pass one to a few samples
SMALL_BATCH = 8


@dataclass(frozen=True)
class JointInfo:
    name: str
    lower: float  # rad or m; -np.inf for a continuous joint
    upper: float  # rad or m; np.inf for a continuous joint
    max_velocity: float  # rad/s (m/s prismatic); np.inf if the model has none
    max_acceleration: float  # rad/s^2; np.inf if the model has none
    max_jerk: float  # rad/s^3; np.inf if the model has none
    kind: str = "revolute"  # "revolute" | "prismatic" | "continuous"


@dataclass(frozen=True)
class MimicInfo:
    """A joint that follows ``leader``: q = multiplier · q_leader + offset (rad or m)."""

    name: str
    leader: str
    multiplier: float
    offset: float
    kind: str = "revolute"  # "revolute" | "prismatic"


def _validate_q(q, dof: int) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.shape != (dof,):
        raise ValueError(f"joint vector has shape {q.shape}, expected ({dof},)")
    if not np.all(np.isfinite(q)):
        raise ValueError("joint vector contains NaN or inf")
    return q


class RobotModel:
    """Kinematic model of one robot (or of one planning group of it).

    Attributes
    ----------
    name, description : str
    joints : tuple of JointInfo
        The joints q refers to, model order (= URDF tree order, depth first).
    model_joints : tuple of JointInfo
        Every independent joint of the robot (= ``joints`` for the whole robot).
    mimic_joints : tuple of MimicInfo
    tool_frame : str
        Default tool frame name (a URDF link).
    frames : tuple of str
        Link names usable as tool frames.
    task_mask : tuple of int
        Controlled rows of the 6-row Jacobian, see :data:`TASK_AXES`.
    branch_indicators : tuple of BranchIndicator
    home : ndarray (dof,)
        Default IK seed.
    warnings : tuple of str
        What the URDF reader left out (ignored tags, meshes not opened).
    root_link : str
        The URDF's root link ("" when not built from a URDF).

    Methods
    -------
    fk(q, frame=None) -> (position (3,), rotation (3, 3))   q: shape (dof,), in rad / m
    fk_many(qs, frame=None) -> (positions (m, 3), rotations (m, 3, 3))
    fk_jacobians(qs, frame=None) -> (positions (m, 3), rotations (m, 3, 3), J (m, 6, dof))
    jacobian(q, frame=None) -> ndarray (6, dof), linear rows first, in the base frame
        orientation (Pinocchio LOCAL_WORLD_ALIGNED)
    planning_group(joints, held=None) -> RobotModel of those joints, the others held
    """

    def __init__(
        self,
        pin_model: pin.Model,
        name: str,
        description: str,
        joints: tuple[JointInfo, ...],
        tool_frame: str,
        task_mask: tuple[int, ...] | None = None,
        branch_indicators: tuple[BranchIndicator, ...] = (),
        home: np.ndarray | None = None,
        urdf: str = "",
        *,
        mimic_joints: tuple[MimicInfo, ...] = (),
        warnings: tuple[str, ...] = (),
        root_link: str = "",
        urdf_joints: Mapping | None = None,
        _group: tuple | None = None,
    ) -> None:
        self._model = pin_model
        self.name = name
        self.description = description
        self.urdf = urdf
        self.mimic_joints = tuple(mimic_joints)
        self.warnings = tuple(warnings)
        self.root_link = root_link
        self.urdf_joints = dict(urdf_joints or {})
        if _group is None:  # the whole robot
            if len(joints) != pin_model.nv:
                raise UrdfError(f"{len(joints)} joints for a model with nv={pin_model.nv}")
            self._batched = BatchedKinematics(pin_model)
            self._qmap = ConfigurationMap(pin_model)
            self.model_joints = tuple(joints)
            self._cols = np.arange(len(joints))
            self._base = np.zeros(len(joints))
            self._root = self
            self._groups: OrderedDict = OrderedDict()
            self._groups_lock = threading.Lock()
        else:
            root, cols, base = _group
            self._batched, self._qmap = root._batched, root._qmap
            self.model_joints = root.model_joints
            self._cols = np.asarray(cols, dtype=int)
            self._base = np.asarray(base, dtype=float)
            self._root = root
        self._whole = self._cols.size == self._base.size
        self._local = threading.local()  # per-thread scratch data (:meth:`_scratch`)
        self._direct = self._whole and self._qmap.identity
        self.joints = tuple(self.model_joints[c] for c in self._cols)
        self._frame_ids: dict[str, int] = {}
        links = []
        for fid, fr in enumerate(pin_model.frames):
            if fr.type == pin.FrameType.BODY:
                self._frame_ids.setdefault(fr.name, fid)
                links.append(fr.name)
        for fid, fr in enumerate(pin_model.frames):  # joint / fixed-joint frames as fallback
            self._frame_ids.setdefault(fr.name, fid)
        self.frames = tuple(links)
        if tool_frame not in self._frame_ids:
            raise UrdfError(f"tool frame {tool_frame!r} is not a link of robot {name!r}")
        self.tool_frame = tool_frame
        self.lower = np.array([j.lower for j in self.joints], dtype=float)
        self.upper = np.array([j.upper for j in self.joints], dtype=float)
        self.lower.setflags(write=False)
        self.upper.setflags(write=False)
        if home is None:  # zero, moved inside the limits
            home = np.clip(np.zeros(len(self.joints)), self.lower, self.upper)
        home = np.asarray(home, dtype=float)
        if home.shape != (len(self.joints),):
            raise UrdfError(f"home has shape {home.shape}, expected ({len(self.joints)},)")
        self.home = np.array(home, dtype=float)
        self.home.setflags(write=False)
        self.task_mask = tuple(task_mask) if task_mask is not None else self._auto_task_mask()
        self.branch_indicators = tuple(branch_indicators)

    # ------------------------------------------------------------------ basic properties
    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def dof(self) -> int:
        return len(self.joints)

    @property
    def pin_model(self) -> pin.Model:
        """The underlying Pinocchio model of the whole robot (read only: do not modify).

        Its configuration is Pinocchio's (continuous joints as cos, sin); use
        :meth:`pinocchio_configuration` to get one from q."""
        return self._model

    @property
    def root_model(self) -> RobotModel:
        """The whole robot's model (``self`` unless this is a planning group)."""
        return self._root

    @property
    def is_whole(self) -> bool:
        """True when every independent joint is planned (nothing is held)."""
        return self._whole

    @property
    def task_axes(self) -> tuple[str, ...]:
        return tuple(TASK_AXES[i] for i in self.task_mask)

    @property
    def controls_orientation(self) -> bool:
        """True if any rotation component is in the task mask."""
        return any(i >= 3 for i in self.task_mask)

    @property
    def max_velocity(self) -> np.ndarray:
        return np.array([j.max_velocity for j in self.joints])

    @property
    def max_acceleration(self) -> np.ndarray:
        return np.array([j.max_acceleration for j in self.joints])

    @property
    def max_jerk(self) -> np.ndarray:
        return np.array([j.max_jerk for j in self.joints])

    def default_limits(self):
        """The model's own limits as :class:`solvers.problem.Limits` (np.inf where absent)."""
        from solvers.problem import Limits

        return Limits(self.max_velocity, self.max_acceleration, self.max_jerk)

    def within_limits(self, q: np.ndarray, tol: float = 1e-9) -> bool:
        """Whether q (dof,) or qs (m, dof) lies inside the joint position limits."""
        q = np.asarray(q, dtype=float)
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol))

    def frame_id(self, frame: str | None) -> int:
        name = self.tool_frame if frame is None else frame
        try:
            return self._frame_ids[name]
        except KeyError:
            raise FrameError(
                f"robot {self.name!r} has no frame {name!r}; links: {', '.join(self.frames)}"
            ) from None

    def __repr__(self) -> str:
        held = "" if self._whole else f", held={len(self._base) - self.dof}"
        return f"RobotModel({self.name!r}, dof={self.dof}, tool_frame={self.tool_frame!r}{held})"

    # ------------------------------------------------------------------ coordinates
    def full_configuration(self, q: np.ndarray) -> np.ndarray:
        """Every independent joint's value (len(model_joints),): q with the held values."""
        q = np.asarray(q, dtype=float)
        if self._whole:
            return np.array(q, dtype=float)
        full = self._base.copy()
        full[self._cols] = q
        return full

    def _full_many(self, qs: np.ndarray) -> np.ndarray:
        if self._whole:
            return qs
        full = np.broadcast_to(self._base, (qs.shape[0], self._base.size)).copy()
        full[:, self._cols] = qs
        return full

    def _pin_q(self, q: np.ndarray) -> np.ndarray:
        if self._direct:
            return q
        return self._qmap(self.full_configuration(q))

    def pinocchio_configuration(self, q: np.ndarray) -> np.ndarray:
        """Pinocchio's configuration vector (pin_model.nq,) of q (dof,)."""
        return np.array(self._pin_q(_validate_q(q, self.dof)))

    def mimic_positions(self, q: np.ndarray) -> dict[str, float]:
        """Position of every mimic joint at q (dof,), by name (rad or m)."""
        full = self.full_configuration(_validate_q(q, self.dof))
        index = {j.name: k for k, j in enumerate(self.model_joints)}
        return {m.name: m.multiplier * float(full[index[m.leader]]) + m.offset
                for m in self.mimic_joints}

    # ------------------------------------------------------------------ structure
    @property
    def joint_order(self) -> tuple[str, ...]:
        """Every movable joint, mimic joints included, in model order."""
        return tuple(self._model.names)[1:]

    @property
    def leaf_links(self) -> tuple[str, ...]:
        """Links that carry no further joint (the ends of the chains), in model order."""
        if self.urdf_joints:
            parents = {j.parent for j in self.urdf_joints.values()}
            return tuple(f for f in self.frames if f not in parents)
        return self.frames

    def joints_above(self, frame: str | None = None) -> tuple[str, ...]:
        """The movable joints (mimic joints included) between the root and ``frame``."""
        fr = self._model.frames[self.frame_id(frame)]
        return tuple(self._model.names[j] for j in self._model.supports[fr.parentJoint][1:])

    # ------------------------------------------------------------------ planning groups
    def chain_joints(self, frame: str | None = None) -> tuple[str, ...]:
        """The independent joints that move ``frame`` (model order): the default planning
        group for Cartesian motion of that frame (a mimic joint on the chain brings its
        leader)."""
        cols = self._batched.chain_columns(self.frame_id(frame))
        return tuple(self.model_joints[c].name for c in cols)

    def planning_group(self, joints: Sequence[str], held: Mapping[str, float] | None = None,
                       tool_frame: str | None = None) -> RobotModel:
        """The model of the planning joints ``joints``; every other joint held.

        Parameters
        ----------
        joints : joint names (independent joints of the robot, any order; the group keeps
            model order)
        held : name -> position (rad or m) for joints not in the group; default for each
            one not named: its neutral position (0 moved inside its limits). Mimic joints
            follow their leader and cannot be named in either.
        tool_frame : the group's default tool frame (default: the robot's); the task mask
            of a group is chosen from the Jacobian rank of this frame.

        Raises
        ------
        PlanningGroupError naming the joint and the field (``planning_joints`` or
        ``held_positions``).
        """
        root = self._root
        cols, base = resolve_group(root.name, root.model_joints, root.mimic_joints, joints,
                                   held)
        frame = root.tool_frame if tool_frame is None else tool_frame
        root.frame_id(frame)  # FrameError when unknown
        if len(cols) == len(base) and frame == root.tool_frame:
            return root
        key = (tuple(cols), tuple(base[k] for k in range(len(base)) if k not in cols), frame)
        with root._groups_lock:
            cached = root._groups.get(key)
            if cached is not None:
                root._groups.move_to_end(key)
                return cached
        group = root._make_group(cols, base, frame)
        with root._groups_lock:
            root._groups[key] = group
            while len(root._groups) > _GROUP_CACHE_SIZE:
                root._groups.popitem(last=False)
        return group

    def _make_group(self, cols: list[int], base: np.ndarray, frame: str) -> RobotModel:
        whole = len(cols) == len(base)
        group = RobotModel(
            self._model, self.name, self.description, (), frame,
            self.task_mask if whole else None, (),
            np.asarray(self.home)[cols], self.urdf, mimic_joints=self.mimic_joints,
            warnings=self.warnings, root_link=self.root_link, urdf_joints=self.urdf_joints,
            _group=(self, cols, base))
        if whole:  # only the tool frame differs
            group.branch_indicators = self.branch_indicators
            return group
        indicators = group_indicators(self.branch_indicators, cols,
                                      len(group.task_mask) == group.dof)
        group.branch_indicators = tuple(indicators)
        return group

    def held_joints(self) -> tuple[HeldJoint, ...]:
        """The joints that do not move in this group and their positions (model order);
        mimic joints held with their leader last. Empty for the whole robot."""
        if self._whole:
            return ()
        return held_joints(self.model_joints, self.mimic_joints, self._cols.tolist(),
                           self._base)

    # ------------------------------------------------------------------ kinematics
    def fk(self, q: np.ndarray, frame: str | None = None):
        """Pose of ``frame`` (default: the tool frame) in the base frame.

        Parameters
        ----------
        q : ndarray (dof,), rad / m

        Returns
        -------
        position : ndarray (3,), m
        rotation : ndarray (3, 3)
        """
        fid = self.frame_id(frame)
        q = _validate_q(q, self.dof)
        return self._fk(self._scratch(), q, fid)

    def _each(self, fn, qs: np.ndarray, fid: int, shapes) -> tuple[np.ndarray, ...]:
        """``fn(data, q, fid)`` of every row of a small batch, stacked: one array per output,
        of shape (m, *shape) (m may be 0)."""
        data = self._scratch()
        out = [fn(data, q, fid) for q in qs]
        return tuple(np.array([o[i] for o in out]).reshape((-1, *shape))
                     for i, shape in enumerate(shapes))

    def _scratch(self):
        """This thread's scratch ``pinocchio.Data`` (creating one costs more than a
        sample's kinematics)."""
        data = getattr(self._local, "data", None)
        if data is None:
            data = self._local.data = self._model.createData()
        return data

    def _fk(self, data, q, fid):
        pin.forwardKinematics(self._model, data, self._pin_q(q))
        m = pin.updateFramePlacement(self._model, data, fid)
        return np.array(m.translation), np.array(m.rotation)

    def _check_samples(self, qs) -> np.ndarray:
        qs = np.asarray(qs, dtype=float)
        if qs.ndim != 2 or qs.shape[1] != self.dof:
            raise ValueError(f"joint samples have shape {qs.shape}, expected (m, {self.dof})")
        if not np.all(np.isfinite(qs)):
            raise ValueError("joint samples contain NaN or inf")
        return qs

    def fk_many(self, qs: np.ndarray, frame: str | None = None):
        """Vectorised :meth:`fk` over samples (:mod:`solvers.kinematics.batched`).

        Parameters
        ----------
        qs : ndarray (m, dof)

        Returns
        -------
        positions : ndarray (m, 3), m
        rotations : ndarray (m, 3, 3)
        """
        fid = self.frame_id(frame)
        qs = self._check_samples(qs)
        if len(qs) <= SMALL_BATCH:
            return self._each(self._fk, qs, fid, ((3,), (3, 3)))
        return self._batched.fk(self._full_many(qs), fid)

    def fk_jacobians(self, qs: np.ndarray, frame: str | None = None):
        """Poses and Jacobians of all samples in one pass.

        qs (m, dof) -> positions (m, 3), rotations (m, 3, 3), J (m, 6, dof) (linear rows
        first, LOCAL_WORLD_ALIGNED, as :meth:`jacobian`).
        """
        fid = self.frame_id(frame)
        qs = self._check_samples(qs)
        if len(qs) <= SMALL_BATCH:
            return self._each(self._fk_jac, qs, fid, ((3,), (3, 3), (6, self.dof)))
        pos, rot, jac = self._batched.fk_jacobian(self._full_many(qs), fid)
        if not self._whole:
            jac = np.ascontiguousarray(jac[:, :, self._cols])
        return pos, rot, jac

    def jacobian(self, q: np.ndarray, frame: str | None = None) -> np.ndarray:
        """Frame Jacobian, shape (6, dof): rows [vx, vy, vz, wx, wy, wz] in world axes.

        Pinocchio LOCAL_WORLD_ALIGNED: the linear rows are the velocity of the frame origin,
        the angular rows its angular velocity, both expressed in the base frame's axes.
        """
        fid = self.frame_id(frame)
        q = _validate_q(q, self.dof)
        jac = pin.computeFrameJacobian(self._model, self._scratch(), self._pin_q(q),
                                       fid, pin.LOCAL_WORLD_ALIGNED)
        return self._columns(jac)

    def _columns(self, jac) -> np.ndarray:
        jac = np.array(jac).reshape(6, self._base.size)
        return jac if self._whole else jac[:, self._cols]

    def fk_jacobian(self, q: np.ndarray, frame: str | None = None):
        """Pose and Jacobian in one pass: (position (3,), rotation (3, 3), J (6, dof))."""
        fid = self.frame_id(frame)
        q = _validate_q(q, self.dof)
        return self._fk_jac(self._scratch(), q, fid)

    def _fk_jac(self, data, q, fid):
        """(position, rotation, J (6, dof)) at q with scratch ``data`` (no validation)."""
        model = self._model
        pin.computeJointJacobians(model, data, self._pin_q(q))  # also runs the FK
        pl = pin.updateFramePlacement(model, data, fid)
        jac = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        return np.array(pl.translation), np.array(pl.rotation), self._columns(jac)

    def jacobians(self, qs: np.ndarray, frame: str | None = None) -> np.ndarray:
        """Vectorised :meth:`jacobian`: qs (m, dof) -> (m, 6, dof)."""
        return self.fk_jacobians(qs, frame)[2]

    def task_jacobian(self, q: np.ndarray, frame: str | None = None) -> np.ndarray:
        """The Jacobian rows of the task mask, shape (len(task_mask), dof)."""
        return self.jacobian(q, frame)[list(self.task_mask)]

    # ------------------------------------------------------------------ singularity measures
    def singular_values(self, q: np.ndarray, frame: str | None = None,
                        task: bool = True) -> np.ndarray:
        """Singular values of the (task-masked if ``task``) Jacobian, descending, shape (k,)."""
        jac = self.task_jacobian(q, frame) if task else self.jacobian(q, frame)
        return np.linalg.svd(jac, compute_uv=False)

    def min_singular_value(self, q: np.ndarray, frame: str | None = None,
                           task: bool = True) -> float:
        """Smallest singular value of the task Jacobian (0 at a singularity).

        Only the first min(task rows, dof) singular values exist; a redundant arm has
        task-rows of them.
        """
        return float(self.singular_values(q, frame, task)[-1])

    def manipulability(self, q: np.ndarray, frame: str | None = None,
                       task: bool = True) -> float:
        """Yoshikawa's manipulability sqrt(det(J Jᵀ)) of the task Jacobian (0 when singular)."""
        return float(np.prod(self.singular_values(q, frame, task)))

    # ------------------------------------------------------------------ pose errors
    @staticmethod
    def pose_error_vector(p, rot, p_target, rot_target) -> np.ndarray:
        """World-aligned error (6,) from pose (p, rot) to the target pose.

        Linear part p_target - p (m); angular part the rotation vector of
        rot_target rotᵀ (rad, world axes), so that J dq ≈ error to first order.
        """
        err = np.empty(6)
        err[:3] = np.asarray(p_target, float) - p
        err[3:] = pin.log3(np.asarray(rot_target, float) @ rot.T)
        return err

    def task_error(self, q: np.ndarray, pose, frame: str | None = None) -> np.ndarray:
        """Masked pose error (len(task_mask),) from fk(q) to ``pose = (p, R)``."""
        p, rot = self.fk(q, frame)
        return self.pose_error_vector(p, rot, pose[0], pose[1])[list(self.task_mask)]

    # ------------------------------------------------------------------ branches
    def branch_signs(self, q: np.ndarray, eps: float = 1e-9) -> tuple[int, ...]:
        """The sign (+1, -1, or 0 on the singular surface) of each branch indicator."""
        q = _validate_q(q, self.dof)
        data = None

        def frame_pose(name):
            nonlocal data
            if data is None:
                data = self._model.createData()
                pin.framesForwardKinematics(self._model, data, self._pin_q(q))
            return data.oMf[self._frame_ids[name]]

        return branch_signs(self.branch_indicators, q, frame_pose, self.task_jacobian, eps)

    def branch_label(self, q: np.ndarray) -> str:
        """Human-readable branch label, e.g. ``"shoulder+,elbow-,wrist+"`` ("" if none).

        A 0 sign (exactly on a singular surface) is written ``0``.
        """
        signs = self.branch_signs(q)
        sym = {1: "+", -1: "-", 0: "0"}
        pairs = zip(self.branch_indicators, signs, strict=True)
        return ",".join(f"{ind.name}{sym[s]}" for ind, s in pairs)

    # ------------------------------------------------------------------ helpers
    def _auto_task_mask(self) -> tuple[int, ...]:
        """Greedy generic-rank choice of the controlled task rows (position first)."""
        rng = np.random.default_rng(12345)
        lo, hi = self.seed_box()
        jacs = self.jacobians(rng.uniform(lo, hi, (4, self.dof)))
        mask: list[int] = []
        rank = 0
        for row in range(6):
            trial = mask + [row]
            r = max(np.linalg.matrix_rank(j[trial], tol=1e-8) for j in jacs)
            if r > rank:
                mask, rank = trial, r
            if rank >= self.dof:
                break
        return tuple(mask)

    def seed_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Finite sampling box for IK seeds: the joint limits, unbounded joints as [-π, π]."""
        lo = np.where(np.isfinite(self.lower), self.lower, -math.pi)
        hi = np.where(np.isfinite(self.upper), self.upper, math.pi)
        return lo, hi
