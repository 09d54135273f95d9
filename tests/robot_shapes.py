"""URDFs in the shapes real robot descriptions have, written by the tests, with their own FK.

Each shape is a list of :class:`J` (joint) records; :func:`urdf` writes the URDF text from it
and :func:`chain_fk` is the closed-form forward kinematics of the same records (a product of
homogeneous matrices: origin translation, origin roll-pitch-yaw, then the joint's rotation
about / translation along its axis), written here independently of the project's code.

Shapes:

- ``ARM7_GRIPPER``: a 7-DOF arm (Franka-Panda-like public geometry and limits) with a hand,
  a TCP link and two prismatic fingers, the second mimicking the first;
- ``CONTINUOUS_WRIST``: a UR5-class 6-DOF arm whose base and last wrist joints are
  continuous;
- ``GANTRY``: a prismatic rail carrying a 6-DOF arm;
- ``TWO_ARM``: a torso with two 3-DOF arms (the tool frame picks the chain);
- :func:`decorate`: adds what real files carry besides kinematics (meshes by package:// and
  relative paths, inertias, materials, transmissions, gazebo and ros2_control tags).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

PI = math.pi


@dataclass(frozen=True)
class J:
    name: str
    type: str  # revolute | prismatic | continuous | fixed
    parent: str
    child: str
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    lower: float = -PI
    upper: float = PI
    velocity: float | None = 2.0
    mimic: tuple[str, float, float] | None = None  # leader, multiplier, offset


# ---------------------------------------------------------------- shapes
_PANDA_LIMITS = [(-2.8973, 2.8973, 2.175), (-1.7628, 1.7628, 2.175), (-2.8973, 2.8973, 2.175),
                 (-3.0718, -0.0698, 2.175), (-2.8973, 2.8973, 2.61), (-0.0175, 3.7525, 2.61),
                 (-2.8973, 2.8973, 2.61)]
_PANDA_ORIGINS = [((0, 0, 0.333), (0, 0, 0)), ((0, 0, 0), (-PI / 2, 0, 0)),
                  ((0, -0.316, 0), (PI / 2, 0, 0)), ((0.0825, 0, 0), (PI / 2, 0, 0)),
                  ((-0.0825, 0.384, 0), (-PI / 2, 0, 0)), ((0, 0, 0), (PI / 2, 0, 0)),
                  ((0.088, 0, 0), (PI / 2, 0, 0))]
ARM7_GRIPPER = [
    *[J(f"arm_joint{k + 1}", "revolute", f"arm_link{k}", f"arm_link{k + 1}", xyz, rpy,
        (0, 0, 1), lo, hi, v)
      for k, ((xyz, rpy), (lo, hi, v)) in enumerate(zip(_PANDA_ORIGINS, _PANDA_LIMITS,
                                                        strict=True))],
    J("arm_joint8", "fixed", "arm_link7", "arm_link8", (0, 0, 0.107)),
    J("hand_joint", "fixed", "arm_link8", "hand", (0, 0, 0), (0, 0, -PI / 4)),
    J("tcp_joint", "fixed", "hand", "hand_tcp", (0, 0, 0.1034)),
    J("finger_joint1", "prismatic", "hand", "left_finger", (0, 0, 0.0584), (0, 0, 0),
      (0, 1, 0), 0.0, 0.04, 0.2),
    J("finger_joint2", "prismatic", "hand", "right_finger", (0, 0, 0.0584), (0, 0, 0),
      (0, -1, 0), 0.0, 0.04, 0.2, mimic=("finger_joint1", 1.0, 0.0)),
]
ARM7_READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
ARM7_JOINTS = tuple(f"arm_joint{k}" for k in range(1, 8))

_UR = [((0, 0, 0), (0, 0, 0)), ((0, 0, 0.089159), (PI / 2, 0, 0)), ((-0.425, 0, 0), (0, 0, 0)),
       ((-0.39225, 0, 0), (0, 0, 0)), ((0, 0, 0.10915), (PI / 2, 0, 0)),
       ((0, 0, 0.09465), (-PI / 2, 0, 0))]  # robots/ur5.urdf: the public UR5 DH parameters
_UR_NAMES = ["shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3"]


def _ur_arm(prefix: str, base: str, continuous: tuple[int, ...] = ()) -> list[J]:
    out = []
    parent = base
    for k, ((xyz, rpy), name) in enumerate(zip(_UR, _UR_NAMES, strict=True)):
        kind = "continuous" if k in continuous else "revolute"
        child = f"{prefix}{name}_link"
        out.append(J(f"{prefix}{name}_joint", kind, parent, child, xyz, rpy, (0, 0, 1),
                     -2 * PI, 2 * PI, 3.15))
        parent = child
    out.append(J(f"{prefix}flange_joint", "fixed", parent, f"{prefix}tool0", (0, 0, 0.0823)))
    return out


CONTINUOUS_WRIST = [J("base_joint", "fixed", "world", "base_link"),
                    *_ur_arm("", "base_link", continuous=(0, 5))]
CONTINUOUS_WRIST_START = np.array([0.0, -1.2, 1.6, -1.9, -1.57, 0.0])
GANTRY = [
    J("rail_joint", "prismatic", "world", "carriage", (0, 0, 0.8), (PI, 0, 0), (1, 0, 0),
      0.0, 2.0, 1.0),
    *_ur_arm("", "carriage"),
]
GANTRY_START = np.array([0.5, 0.0, -1.2, 1.6, -1.9, -1.57, 0.0])


def _arm3(side: str, y: float) -> list[J]:
    return [
        J(f"{side}_shoulder_joint", "revolute", "torso", f"{side}_upper", (0, y, 0.4),
          (0, 0, 0), (0, 0, 1), -PI, PI, 1.5),
        J(f"{side}_elbow_joint", "revolute", f"{side}_upper", f"{side}_fore", (0, 0, 0.1),
          (0, 0, 0), (0, 1, 0), -2.5, 2.5, 1.5),
        J(f"{side}_wrist_joint", "revolute", f"{side}_fore", f"{side}_hand", (0.4, 0, 0),
          (0, 0, 0), (0, 1, 0), -2.5, 2.5, 2.0),
        J(f"{side}_tool_joint", "fixed", f"{side}_hand", f"{side}_tool", (0.3, 0, 0)),
    ]


TWO_ARM = [J("torso_joint", "fixed", "base_link", "torso", (0, 0, 0.5)),
           *_arm3("left", 0.25), *_arm3("right", -0.25)]
TWO_ARM_START = {"left": np.array([0.3, -0.4, 0.9]), "right": np.array([-0.3, -0.5, 1.0])}


# ---------------------------------------------------------------- writing
def _v(values) -> str:
    return " ".join(repr(float(v)) for v in values)


def urdf(joints: list[J], name: str = "robot") -> str:
    links = []
    for j in joints:
        for ln in (j.parent, j.child):
            if ln not in links:
                links.append(ln)
    out = [f'<?xml version="1.0"?>\n<robot name="{name}">']
    out += [f'  <link name="{ln}"/>' for ln in links]
    for j in joints:
        body = [f'<parent link="{j.parent}"/>', f'<child link="{j.child}"/>',
                f'<origin xyz="{_v(j.xyz)}" rpy="{_v(j.rpy)}"/>']
        if j.type != "fixed":
            body.append(f'<axis xyz="{_v(j.axis)}"/>')
            attrs = []
            if j.type != "continuous":
                attrs.append(f'lower="{j.lower!r}" upper="{j.upper!r}"')
            if j.velocity is not None:
                attrs.append(f'velocity="{j.velocity!r}"')
            attrs.append('effort="87"')
            body.append(f"<limit {' '.join(attrs)}/>")
            if j.mimic is not None:
                body.append(f'<mimic joint="{j.mimic[0]}" multiplier="{j.mimic[1]!r}" '
                            f'offset="{j.mimic[2]!r}"/>')
        out.append(f'  <joint name="{j.name}" type="{j.type}">' + "".join(body) + "</joint>")
    out.append("</robot>")
    return "\n".join(out)


MESH_FILES = ("package://acme_description/meshes/visual/link.dae",
              "meshes/collision/link.stl", "file:///nonexistent/isochron/hand.obj")


def decorate(text: str) -> str:
    """The same robot as a real file carries it: meshes, inertias, materials, transmissions,
    gazebo and ros2_control tags (none of it kinematics)."""
    first_joint = text.split('<joint name="', 1)[1].split('"', 1)[0]
    extra_link = (
        '<visual><origin xyz="0 0 0"/><geometry><mesh filename="{0}" scale="1 1 1"/>'
        '</geometry><material name="grey"><color rgba="0.5 0.5 0.5 1"/>'
        '<texture filename="package://acme_description/textures/t.png"/></material></visual>'
        '<collision><geometry><mesh filename="{1}"/></geometry></collision>'
        '<inertial><mass value="1.2"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" '
        'izz="0.01"/></inertial>')
    lines = []
    for line in text.split("\n"):
        if line.strip().startswith("<link name=") and line.strip().endswith("/>"):
            name = line.strip()[len('<link name="'):-3]
            lines.append(f'  <link name="{name}">'
                         + extra_link.format(MESH_FILES[0], MESH_FILES[1]) + "</link>")
        elif line.strip() == "</robot>":
            lines += [
                f'  <transmission name="{first_joint}_trans"><type>transmission_interface/'
                f'SimpleTransmission</type><joint name="{first_joint}"><hardwareInterface>'
                'hardware_interface/PositionJointInterface</hardwareInterface></joint>'
                f'<actuator name="{first_joint}_motor"><mechanicalReduction>1</mechanical'
                'Reduction></actuator></transmission>',
                '  <gazebo><plugin name="gazebo_ros_control" filename="libgazebo_ros_control.so">'
                '<robotNamespace>/acme</robotNamespace></plugin></gazebo>',
                f'  <gazebo reference="{first_joint}"><mesh filename="{MESH_FILES[2]}"/>'
                '</gazebo>',
                '  <ros2_control name="acme" type="system"><hardware><plugin>mock_components/'
                'GenericSystem</plugin></hardware></ros2_control>',
                '  <material name="grey"><color rgba="0.5 0.5 0.5 1"/></material>',
                "</robot>",
            ]
        else:
            lines.append(line.replace("</joint>", '<dynamics damping="0.1" friction="0.0"/>'
                                      '<safety_controller k_velocity="10"/></joint>'))
    return "\n".join(lines)


# ---------------------------------------------------------------- closed-form FK
def _rpy(r, p, y) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                              math.cos(y), math.sin(y))
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _axis_rotation(axis, angle) -> np.ndarray:
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def joint_value(joints: list[J], q: dict[str, float], name: str) -> float:
    j = next(x for x in joints if x.name == name)
    if j.mimic is not None:
        leader, mult, off = j.mimic
        return mult * joint_value(joints, q, leader) + off
    return float(q.get(name, 0.0))


def chain_fk(joints: list[J], q: dict[str, float], tip: str) -> tuple[np.ndarray, np.ndarray]:
    """Pose (position (3,), rotation (3, 3)) of link ``tip`` in the root link's frame;
    joints absent from ``q`` at 0 (mimic joints from their leader)."""
    by_child = {j.child: j for j in joints}
    path = []
    link = tip
    while link in by_child:
        path.append(by_child[link])
        link = by_child[link].parent
    t = np.eye(4)
    for j in reversed(path):
        m = np.eye(4)
        m[:3, :3] = _rpy(*j.rpy)
        m[:3, 3] = j.xyz
        t = t @ m
        if j.type == "fixed":
            continue
        v = joint_value(joints, q, j.name)
        m = np.eye(4)
        if j.type == "prismatic":
            m[:3, 3] = v * np.asarray(j.axis, float) / np.linalg.norm(j.axis)
        else:
            m[:3, :3] = _axis_rotation(j.axis, v)
        t = t @ m
    return t[:3, 3], t[:3, :3]


def leaf_links(joints: list[J]) -> list[str]:
    parents = {j.parent for j in joints}
    return [j.child for j in joints if j.child not in parents]
