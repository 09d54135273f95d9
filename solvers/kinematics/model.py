"""Robot kinematic model: loading, forward kinematics, Jacobians, singularity measures.

The lecture's §1 pipeline needs the direct geometric model x = f(q) of the robot (for the
dense deviation check of §5) and its Jacobian J(q) = ∂f/∂q (eq. 1–2, q̇ = J⁻¹(q) ẋ). Both come
from Pinocchio (``pin.buildModelFromXML``, kinematic model only).

One immutable :class:`RobotModel` per robot per process (Pinocchio's Model); every
computation makes its own scratch ``pinocchio.Data``, so there is no shared mutable state and
models can be used from several threads.

URDF policy (:func:`load_urdf`)
-------------------------------
* Only the kinematic tree is read. Before Pinocchio sees the document it is rebuilt from the
  ``<link name>`` and ``<joint>`` elements alone (origin, axis, limit, parent, child), so no
  ``<visual>``, ``<collision>``, mesh file name, ``package://`` URI or any other path a URDF
  names ever reaches a parser that could open it. ``<!DOCTYPE``/``<!ENTITY`` are refused.
* Joint types: ``revolute`` and ``prismatic`` (``<limit lower upper>`` required, lower < upper),
  ``continuous`` (turned into an unbounded revolute joint: position limits ±inf, so
  ``nq == nv``), ``fixed`` (merged into frames). ``floating``, ``planar``, ``spherical``,
  mimic joints and anything else raise :class:`UrdfError`.
* ``<limit velocity>`` is optional (np.inf when absent or 0); URDF cannot hold acceleration and
  jerk limits, so they are np.inf for URDFs sent in a request and come from
  ``robots/robots.yaml`` for the built-in robots.

Task space
----------
``task_mask``: indices into the 6 rows of the Jacobian ``[x, y, z, rx, ry, rz]`` (world axes)
that the robot controls. The 2-DOF planar arm controls ``[x, y]``, the SCARA ``[x, y, z, rz]``,
6- and 7-DOF arms all six. For a URDF sent in a request it is chosen automatically from the
generic Jacobian rank: rows are added greedily in the order x, y, z, rx, ry, rz while they raise
the rank (position first).
"""

from __future__ import annotations

import math
import os
import threading
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from solvers.kinematics.batched import BatchedKinematics

TASK_AXES: tuple[str, ...] = ("x", "y", "z", "rx", "ry", "rz")

MAX_URDF_CHARS = 4_000_000
MAX_JOINTS = 64

_SUPPORTED_MOVING = ("revolute", "prismatic", "continuous")


class UrdfError(ValueError):
    """A URDF document that cannot be turned into a kinematic model (message says why)."""


class FrameError(ValueError):
    """A frame name the robot model does not have."""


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
class BranchIndicator:
    """One sign that distinguishes IK branches (elbow, shoulder, wrist).

    ``kind == "sin"``: sign of sin(q[joint]). ``kind == "position"``: sign of coordinate
    ``axis`` (0..2) of the origin of frame ``frame`` expressed in frame ``in_frame``.
    ``kind == "det"``: sign of det of the square task Jacobian (fallback for URDFs).
    """

    name: str
    kind: str
    joint: int = -1
    frame: str = ""
    in_frame: str = ""
    axis: int = 0


def _validate_q(q, dof: int) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.shape != (dof,):
        raise ValueError(f"joint vector has shape {q.shape}, expected ({dof},)")
    if not np.all(np.isfinite(q)):
        raise ValueError("joint vector contains NaN or inf")
    return q


class RobotModel:
    """Kinematic model of one robot.

    Attributes
    ----------
    name, description : str
    joints : tuple of JointInfo, model order (= URDF tree order, depth first)
    tool_frame : str
        Default tool frame name (a URDF link).
    frames : tuple of str
        Link names usable as tool frames.
    task_mask : tuple of int
        Controlled rows of the 6-row Jacobian, see :data:`TASK_AXES`.
    branch_indicators : tuple of BranchIndicator
    home : ndarray (dof,)
        Default IK seed.

    Methods
    -------
    fk(q, frame=None) -> (position (3,), rotation (3, 3))   q: shape (dof,), in rad / m
    fk_many(qs, frame=None) -> (positions (m, 3), rotations (m, 3, 3))
    fk_jacobians(qs, frame=None) -> (positions (m, 3), rotations (m, 3, 3), J (m, 6, dof))
    jacobian(q, frame=None) -> ndarray (6, dof), linear rows first, in the base frame
        orientation (Pinocchio LOCAL_WORLD_ALIGNED)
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
    ) -> None:
        self._model = pin_model
        self._batched = BatchedKinematics(pin_model)
        self.name = name
        self.description = description
        self.joints = tuple(joints)
        self.urdf = urdf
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
        """The underlying Pinocchio model (read only: do not modify)."""
        return self._model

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
        return f"RobotModel({self.name!r}, dof={self.dof}, tool_frame={self.tool_frame!r})"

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
        data = self._model.createData()
        pin.forwardKinematics(self._model, data, q)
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
        return self._batched.fk(self._check_samples(qs), fid)

    def fk_jacobians(self, qs: np.ndarray, frame: str | None = None):
        """Poses and Jacobians of all samples in one pass.

        qs (m, dof) -> positions (m, 3), rotations (m, 3, 3), J (m, 6, dof) (linear rows
        first, LOCAL_WORLD_ALIGNED, as :meth:`jacobian`).
        """
        fid = self.frame_id(frame)
        return self._batched.fk_jacobian(self._check_samples(qs), fid)

    def jacobian(self, q: np.ndarray, frame: str | None = None) -> np.ndarray:
        """Frame Jacobian, shape (6, dof): rows [vx, vy, vz, wx, wy, wz] in world axes.

        Pinocchio LOCAL_WORLD_ALIGNED: the linear rows are the velocity of the frame origin,
        the angular rows its angular velocity, both expressed in the base frame's axes.
        """
        fid = self.frame_id(frame)
        q = _validate_q(q, self.dof)
        data = self._model.createData()
        return np.array(
            pin.computeFrameJacobian(self._model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
        )

    def fk_jacobian(self, q: np.ndarray, frame: str | None = None):
        """Pose and Jacobian in one pass: (position (3,), rotation (3, 3), J (6, dof))."""
        fid = self.frame_id(frame)
        q = _validate_q(q, self.dof)
        return self._fk_jac(self._model.createData(), q, fid)

    def _fk_jac(self, data, q, fid):
        model = self._model
        pin.computeJointJacobians(model, data, q)  # also runs forward kinematics
        pl = pin.updateFramePlacement(model, data, fid)
        jac = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        return np.array(pl.translation), np.array(pl.rotation), np.array(jac)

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
        out = []
        data = None
        for ind in self.branch_indicators:
            if ind.kind == "sin":
                v = math.sin(q[ind.joint])
            elif ind.kind == "position":
                if data is None:
                    data = self._model.createData()
                    pin.framesForwardKinematics(self._model, data, q)
                a = data.oMf[self._frame_ids[ind.in_frame]]
                b = data.oMf[self._frame_ids[ind.frame]]
                v = float((a.rotation.T @ (b.translation - a.translation))[ind.axis])
            elif ind.kind == "det":
                jac = self.task_jacobian(q)
                scale = float(np.prod(np.linalg.norm(jac, axis=1)) or 1.0)
                v = float(np.linalg.det(jac)) / scale
            else:  # pragma: no cover - validated at construction
                raise ValueError(ind.kind)
            out.append(0 if abs(v) <= eps else (1 if v > 0 else -1))
        return tuple(out)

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
        lo = np.where(np.isfinite(self.lower), self.lower, -math.pi)
        hi = np.where(np.isfinite(self.upper), self.upper, math.pi)
        jacs = [self.jacobian(rng.uniform(lo, hi)) for _ in range(4)]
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


# ====================================================================== URDF loading
def _floats(text: str | None, n: int, what: str, default: tuple[float, ...]) -> list[float]:
    if text is None:
        return list(default)
    parts = text.split()
    if len(parts) != n:
        raise UrdfError(f"{what}: expected {n} numbers, got {text!r}")
    try:
        vals = [float(v) for v in parts]
    except ValueError:
        raise UrdfError(f"{what}: not numbers: {text!r}") from None
    if not all(math.isfinite(v) for v in vals):
        raise UrdfError(f"{what}: NaN or inf in {text!r}")
    return vals


def _attr_float(el: ET.Element, key: str, what: str) -> float | None:
    val = el.get(key)
    if val is None:
        return None
    try:
        out = float(val)
    except ValueError:
        raise UrdfError(f"{what}: {key}={val!r} is not a number") from None
    if not math.isfinite(out):
        raise UrdfError(f"{what}: {key}={val!r} is not finite")
    return out


@dataclass(frozen=True)
class _ParsedJoint:
    name: str
    kind: str  # revolute | prismatic | continuous | fixed
    lower: float
    upper: float
    velocity: float


def sanitize_urdf(text: str) -> tuple[str, str, dict[str, _ParsedJoint]]:
    """Validate URDF text and rebuild it with the kinematic elements only.

    Returns (robot name, kinematic-only XML for Pinocchio, joints by name). The output XML
    contains only ``<robot>``, ``<link name>`` and ``<joint>`` with ``parent``, ``child``,
    ``origin``, ``axis`` and ``limit``: no file name or URI of the input survives.
    Raises :class:`UrdfError` with the reason.
    """
    if isinstance(text, bytes | bytearray):
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise UrdfError(f"URDF is not UTF-8 text: {exc}") from None
    if not isinstance(text, str):
        raise UrdfError(f"URDF must be text, got {type(text).__name__}")
    if not text.strip():
        raise UrdfError("URDF is empty")
    if len(text) > MAX_URDF_CHARS:
        raise UrdfError(f"URDF is {len(text)} characters, more than the {MAX_URDF_CHARS} allowed")
    upper_text = text.upper()
    if "<!DOCTYPE" in upper_text or "<!ENTITY" in upper_text:
        raise UrdfError("URDF with a DOCTYPE or ENTITY declaration is refused")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise UrdfError(f"URDF is not well-formed XML: {exc}") from None
    if root.tag != "robot":
        raise UrdfError(f"URDF root element is <{root.tag}>, expected <robot>")
    robot_name = root.get("name") or "urdf"

    link_names: list[str] = []
    for link in root.findall("link"):
        lname = link.get("name")
        if not lname:
            raise UrdfError("a <link> has no name")
        if lname in link_names:
            raise UrdfError(f"link {lname!r} is defined twice")
        link_names.append(lname)
    if not link_names:
        raise UrdfError("URDF has no <link>")
    links = set(link_names)

    out_root = ET.Element("robot", {"name": robot_name})
    for lname in link_names:
        ET.SubElement(out_root, "link", {"name": lname})

    joints: dict[str, _ParsedJoint] = {}
    parent_of: dict[str, str] = {}
    n_moving = 0
    for jel in root.findall("joint"):
        jname = jel.get("name")
        if not jname:
            raise UrdfError("a <joint> has no name")
        if jname in joints:
            raise UrdfError(f"joint {jname!r} is defined twice")
        jtype = jel.get("type")
        what = f"joint {jname!r}"
        if jtype not in (*_SUPPORTED_MOVING, "fixed"):
            raise UrdfError(
                f"{what} has type {jtype!r}; supported: revolute, prismatic, continuous, fixed"
            )
        if jel.find("mimic") is not None:
            raise UrdfError(f"{what} is a mimic joint; mimic joints are not supported")
        pel, cel = jel.find("parent"), jel.find("child")
        parent = None if pel is None else pel.get("link")
        child = None if cel is None else cel.get("link")
        if not parent or not child:
            raise UrdfError(f"{what} needs <parent link=...> and <child link=...>")
        for ln in (parent, child):
            if ln not in links:
                raise UrdfError(f"{what} names link {ln!r}, which is not defined")
        if child in parent_of:
            raise UrdfError(f"link {child!r} is the child of two joints")
        if parent == child:
            raise UrdfError(f"{what} connects link {parent!r} to itself")
        parent_of[child] = parent
        oel = jel.find("origin")
        xyz = _floats(None if oel is None else oel.get("xyz"), 3, f"{what} origin xyz",
                      (0.0, 0.0, 0.0))
        rpy = _floats(None if oel is None else oel.get("rpy"), 3, f"{what} origin rpy",
                      (0.0, 0.0, 0.0))
        new = ET.SubElement(out_root, "joint", {"name": jname})
        ET.SubElement(new, "parent", {"link": parent})
        ET.SubElement(new, "child", {"link": child})
        ET.SubElement(new, "origin", {"xyz": " ".join(repr(v) for v in xyz),
                                      "rpy": " ".join(repr(v) for v in rpy)})
        if jtype == "fixed":
            new.set("type", "fixed")
            joints[jname] = _ParsedJoint(jname, "fixed", 0.0, 0.0, 0.0)
            continue
        n_moving += 1
        ael = jel.find("axis")
        axis = _floats(None if ael is None else ael.get("xyz"), 3, f"{what} axis",
                       (1.0, 0.0, 0.0))
        norm = math.sqrt(sum(a * a for a in axis))
        if norm < 1e-9:
            raise UrdfError(f"{what} has a zero axis")
        axis = [a / norm for a in axis]
        ET.SubElement(new, "axis", {"xyz": " ".join(repr(a) for a in axis)})
        lel = jel.find("limit")
        velocity = None
        if lel is not None:
            velocity = _attr_float(lel, "velocity", f"{what} limit")
        if velocity is not None and velocity < 0:
            raise UrdfError(f"{what} has a negative velocity limit {velocity}")
        vel = math.inf if not velocity else velocity
        if jtype == "continuous":
            lower, upper = -math.inf, math.inf
            pin_lower, pin_upper = -1e9, 1e9
        else:
            if lel is None:
                raise UrdfError(f"{what} ({jtype}) has no <limit lower=... upper=...>")
            lower = _attr_float(lel, "lower", f"{what} limit")
            upper = _attr_float(lel, "upper", f"{what} limit")
            if lower is None or upper is None:
                raise UrdfError(f"{what} ({jtype}) <limit> needs both lower and upper")
            if not lower < upper:
                raise UrdfError(f"{what} has lower limit {lower} >= upper limit {upper}")
            pin_lower, pin_upper = lower, upper
        new.set("type", "revolute" if jtype == "continuous" else jtype)
        ET.SubElement(new, "limit", {
            "lower": repr(pin_lower), "upper": repr(pin_upper),
            "velocity": repr(vel if math.isfinite(vel) else 1e9), "effort": "1e9",
        })
        joints[jname] = _ParsedJoint(jname, jtype, lower, upper, vel)
    if n_moving == 0:
        raise UrdfError("URDF has no movable joint (revolute, prismatic or continuous)")
    if n_moving > MAX_JOINTS:
        raise UrdfError(f"URDF has {n_moving} movable joints, more than the {MAX_JOINTS} allowed")
    roots = [ln for ln in link_names if ln not in parent_of]
    if len(roots) != 1:
        raise UrdfError(f"URDF must have exactly one root link, found {len(roots)}: "
                        f"{', '.join(roots[:5])}")
    # cycle check: every link must reach the root
    for ln in link_names:
        seen = set()
        cur = ln
        while cur in parent_of:
            if cur in seen:
                raise UrdfError(f"the joints form a cycle through link {cur!r}")
            seen.add(cur)
            cur = parent_of[cur]
    return robot_name, ET.tostring(out_root, encoding="unicode"), joints


def _default_tool_frame(model: pin.Model) -> str:
    """The deepest link (most movable joints above it); ties go to the last one in the tree."""
    best, best_depth = None, -1
    for fr in model.frames:
        if fr.type != pin.FrameType.BODY:
            continue
        depth, j = 0, fr.parentJoint
        while j > 0:
            depth += 1
            j = model.parents[j]
        if depth >= best_depth:
            best, best_depth = fr.name, depth
    return best


def load_urdf(text: str, name: str | None = None, *, description: str = "",
              tool_frame: str | None = None, max_acceleration=None, max_jerk=None,
              task: list[str] | None = None, branches: list[dict] | None = None,
              home=None) -> RobotModel:
    """Build the kinematic model only from URDF text; never opens a file it names.

    Parameters
    ----------
    text : str
        The URDF document.
    name : str, optional
        Model name (default: the URDF's robot name).
    tool_frame : str, optional
        Default tool frame; default: the deepest link (a ``tool0`` link if present).
    max_acceleration, max_jerk : sequence (dof,), optional
        Limits URDF cannot hold (default np.inf).
    task : list of axis names, optional
        Task mask (see :data:`TASK_AXES`); default from the Jacobian rank.
    branches : list of dict, optional
        Branch indicators as in robots.yaml; default: the sign of det(J_task) when the task
        Jacobian is square, else none.

    Raises
    ------
    UrdfError
        For malformed documents (reason in the message).
    """
    robot_name, xml, parsed = sanitize_urdf(text)
    try:
        model = pin.buildModelFromXML(xml)
    except Exception as exc:  # pinocchio raises ValueError/RuntimeError with its own text
        raise UrdfError(f"Pinocchio could not build the model: {exc}") from None
    if model.nq != model.nv:
        raise UrdfError(f"model has nq={model.nq} != nv={model.nv}")
    names = list(model.names)[1:]
    moving = [j for j in parsed.values() if j.kind != "fixed"]
    if len(names) != len(moving) or model.nq != len(moving):
        raise UrdfError(f"model has {model.nq} coordinates for {len(moving)} movable joints "
                        "(is every link connected to the root?)")
    dof = len(names)

    def per_joint(vals, what):
        if vals is None:
            return [math.inf] * dof
        vals = [float(v) for v in vals]
        if len(vals) != dof:
            raise UrdfError(f"{what}: {len(vals)} values for {dof} joints")
        return vals

    acc = per_joint(max_acceleration, "max_acceleration")
    jerk = per_joint(max_jerk, "max_jerk")
    joints = tuple(
        JointInfo(n, parsed[n].lower, parsed[n].upper, parsed[n].velocity, acc[i], jerk[i],
                  parsed[n].kind)
        for i, n in enumerate(names)
    )
    if tool_frame is None:
        body = {f.name for f in model.frames if f.type == pin.FrameType.BODY}
        tool_frame = "tool0" if "tool0" in body else _default_tool_frame(model)
    task_mask = None
    if task is not None:
        try:
            task_mask = tuple(sorted(TASK_AXES.index(a) for a in task))
        except ValueError:
            raise UrdfError(f"task axes {task} not all in {TASK_AXES}") from None
    robot = RobotModel(model, name or robot_name, description or f"URDF robot {robot_name!r}",
                       joints, tool_frame, task_mask, (), home, urdf=text)
    indicators = []
    if branches is None:
        if len(robot.task_mask) == robot.dof:
            indicators.append(BranchIndicator("det", "det"))
    else:
        for b in branches:
            kind = b.get("kind")
            if kind == "sin":
                if b.get("joint") not in names:
                    raise UrdfError(f"branch indicator {b}: unknown joint")
                indicators.append(BranchIndicator(b["name"], "sin", joint=names.index(b["joint"])))
            elif kind == "position":
                for key in ("frame", "in"):
                    if b.get(key) not in robot.frames:
                        raise UrdfError(f"branch indicator {b}: unknown link {b.get(key)!r}")
                indicators.append(BranchIndicator(b["name"], "position", frame=b["frame"],
                                                  in_frame=b["in"], axis="xyz".index(b["axis"])))
            elif kind == "det":
                indicators.append(BranchIndicator(b.get("name", "det"), "det"))
            else:
                raise UrdfError(f"branch indicator {b}: unknown kind {kind!r}")
    robot.branch_indicators = tuple(indicators)
    return robot


# ====================================================================== built-in robots
def robots_dir() -> Path:
    """Directory of the built-in URDFs: $ISOCHRON_ROBOTS_DIR, else <repo>/robots."""
    env = os.environ.get("ISOCHRON_ROBOTS_DIR")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[2] / "robots"


_BUILTIN: dict[str, RobotModel] | None = None
_BUILTIN_LOCK = threading.Lock()


def _load_builtin(directory: Path) -> dict[str, RobotModel]:
    import yaml

    if not directory.is_dir():
        raise FileNotFoundError(f"built-in robots directory {directory} does not exist "
                                "(set ISOCHRON_ROBOTS_DIR)")
    meta_path = directory / "robots.yaml"
    meta = yaml.safe_load(meta_path.read_text()) if meta_path.exists() else {}
    out: dict[str, RobotModel] = {}
    for path in sorted(directory.glob("*.urdf")):
        name = path.stem
        m = (meta or {}).get(name, {}) or {}
        out[name] = load_urdf(
            path.read_text(), name, description=m.get("description", ""),
            tool_frame=m.get("tool_frame"), max_acceleration=m.get("max_acceleration"),
            max_jerk=m.get("max_jerk"), task=m.get("task"), branches=m.get("branches"),
            home=m.get("home"),
        )
    return out


def builtin_robots() -> dict[str, RobotModel]:
    """The built-in robots by name (loaded once per process from robots/*.urdf)."""
    global _BUILTIN
    if _BUILTIN is None:
        with _BUILTIN_LOCK:
            if _BUILTIN is None:
                _BUILTIN = _load_builtin(robots_dir())
    return dict(_BUILTIN)


def get_robot(name: str) -> RobotModel:
    """One built-in robot by name; KeyError naming the known robots if unknown."""
    robots = builtin_robots()
    try:
        return robots[name]
    except KeyError:
        raise KeyError(f"unknown robot {name!r}; built-in: {', '.join(sorted(robots))}") from None
