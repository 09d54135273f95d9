"""Building the robot model from URDF text (:func:`load_urdf`).

The document goes through :func:`solvers.kinematics.urdf.read_urdf` first (kinematic tree
only, nothing it names is opened); Pinocchio builds the model from the sanitised XML, mimic
joints included; continuous joints stay Pinocchio's (cos θ, sin θ) joints inside the model,
the robot model takes their plain angle.
"""

from __future__ import annotations

import math

import pinocchio as pin

from solvers.kinematics.errors import UrdfError
from solvers.kinematics.robot import TASK_AXES, BranchIndicator, JointInfo, MimicInfo, RobotModel
from solvers.kinematics.urdf import read_urdf


def _default_tool_frame(model: pin.Model, gripper_joints: set[int]) -> str:
    """The deepest link, counting movable joints then all joints, ties to the last in the
    tree; links below a gripper joint (a mimic joint or a mimic leader) are passed over
    while another moving link exists."""
    best, best_key = None, None
    for fr in model.frames:
        if fr.type != pin.FrameType.BODY:
            continue
        depth, j, gripper = 0, fr.parentJoint, False
        while j > 0:
            depth += 1
            gripper = gripper or j in gripper_joints
            j = model.parents[j]
        key = (depth > 0 and not gripper, depth, _fixed_depth(model, fr))
        if best_key is None or key >= best_key:
            best, best_key = fr.name, key
    return best


def _fixed_depth(model: pin.Model, frame) -> int:
    """How many frames lie between a body frame and its parent joint (fixed joints)."""
    n, f = 0, frame
    while f.parentFrame != 0 and model.frames[f.parentFrame].parentJoint == frame.parentJoint:
        n += 1
        f = model.frames[f.parentFrame]
        if n > len(model.frames):  # pragma: no cover - defensive
            break
    return n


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
        Default tool frame; default: a ``tool0`` link if present, else the deepest link
        not below a gripper (mimic) joint.
    max_acceleration, max_jerk : sequence (dof,), optional
        Limits URDF cannot hold (default np.inf), one per independent joint.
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
    doc = read_urdf(text)
    has_mimic = any(j.mimic is not None for j in doc.joints.values())
    try:
        model = pin.buildModelFromXML(doc.xml, mimic=has_mimic)
    except Exception as exc:  # pinocchio raises ValueError/RuntimeError with its own text
        raise UrdfError(f"Pinocchio could not build the model: {exc}") from None
    names, mimics, gripper = [], [], set()
    for i in range(1, model.njoints):
        jname = model.names[i]
        parsed = doc.joints.get(jname)
        if parsed is None:  # pragma: no cover - Pinocchio names joints after the URDF
            raise UrdfError(f"Pinocchio built an unknown joint {jname!r}")
        if model.joints[i].shortname() == "JointModelMimic":
            leader, mult, off = parsed.mimic
            mimics.append(MimicInfo(jname, leader, mult, off,
                                    "prismatic" if parsed.kind == "prismatic" else "revolute"))
            gripper.add(i)
            gripper.add(model.getJointId(leader))
        else:
            if parsed.mimic is not None:
                raise UrdfError(f"joint {jname!r}: Pinocchio did not build its mimic relation")
            names.append(jname)
    moving = [j for j in doc.joints.values() if j.kind != "fixed"]
    if len(names) + len(mimics) != len(moving) or model.nv != len(names):
        raise UrdfError(f"model has {model.nv} coordinates for {len(moving)} movable joints "
                        f"({len(mimics)} mimic; is every link connected to the root?)")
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
        JointInfo(n, doc.joints[n].lower, doc.joints[n].upper, doc.joints[n].velocity,
                  acc[i], jerk[i], doc.joints[n].kind)
        for i, n in enumerate(names)
    )
    if tool_frame is None:
        body = {f.name for f in model.frames if f.type == pin.FrameType.BODY}
        tool_frame = "tool0" if "tool0" in body else _default_tool_frame(model, gripper)
    task_mask = None
    if task is not None:
        try:
            task_mask = tuple(sorted(TASK_AXES.index(a) for a in task))
        except ValueError:
            raise UrdfError(f"task axes {task} not all in {TASK_AXES}") from None
    robot = RobotModel(model, name or doc.robot_name,
                       description or f"URDF robot {doc.robot_name!r}", joints, tool_frame,
                       task_mask, (), home, urdf=text, mimic_joints=tuple(mimics),
                       warnings=doc.warnings, root_link=doc.root, urdf_joints=doc.joints)
    robot.branch_indicators = _indicators(robot, names, branches)
    return robot


def _indicators(robot: RobotModel, names: list[str], branches) -> tuple[BranchIndicator, ...]:
    indicators = []
    if branches is None:
        if len(robot.task_mask) == robot.dof:
            indicators.append(BranchIndicator("det", "det"))
        return tuple(indicators)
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
    return tuple(indicators)
