"""URDF reading and sanitising: the kinematic tree only, and what was left out.

Policy
------
* Only the kinematic tree is read. Before Pinocchio sees the document it is rebuilt from the
  ``<link name>`` and ``<joint>`` elements alone (origin, axis, limit, parent, child, mimic),
  so no ``<visual>``, ``<collision>``, mesh file name, ``package://`` URI or any other path a
  URDF names ever reaches a parser that could open it. ``<!DOCTYPE``/``<!ENTITY`` are refused.
  What is left out (transmissions, simulator tags, meshes, inertias...) is listed in the
  :class:`UrdfDocument`'s ``warnings`` so a user can see it (DescribeRobot).
* Joint types: ``revolute`` and ``prismatic`` (``<limit lower upper>`` required,
  lower < upper), ``continuous`` (no position limit: Pinocchio's unbounded revolute joint,
  nq = 2, nv = 1; the robot model takes the plain angle), ``fixed`` (merged into frames).
  ``floating``, ``planar``, ``spherical`` and anything else raise :class:`UrdfError`.
* ``<mimic joint multiplier offset>``: the joint follows its leader,
  q = multiplier · q_leader + offset (Pinocchio builds it); the leader must be a movable,
  non-mimic joint of the same kind, the multiplier non-zero.
* ``<limit velocity>`` is optional (np.inf when absent or 0; effort is ignored); URDF cannot
  hold acceleration and jerk limits.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections import Counter
from dataclasses import dataclass

from solvers.kinematics.errors import UrdfError

MAX_URDF_CHARS = 4_000_000
MAX_JOINTS = 64

_SUPPORTED_MOVING = ("revolute", "prismatic", "continuous")
# children of <robot> that carry no kinematics (warned about, never read further)
_LINK_PARTS = ("visual", "collision", "inertial")


@dataclass(frozen=True)
class UrdfJoint:
    """One joint as the sanitiser read it.

    kind : revolute | prismatic | continuous | fixed; lower/upper in rad or m (±inf for a
    continuous joint, 0 for a fixed one); velocity in rad/s or m/s (inf when absent);
    mimic : (leader name, multiplier, offset) or None; parent/child : link names.
    """

    name: str
    kind: str
    lower: float
    upper: float
    velocity: float
    parent: str = ""
    child: str = ""
    mimic: tuple[str, float, float] | None = None


@dataclass(frozen=True)
class UrdfDocument:
    """A sanitised URDF.

    robot_name; xml : kinematic-only XML for Pinocchio (no file name or URI of the input);
    joints : name -> UrdfJoint (document order); links : link names (document order);
    root : the root link; warnings : what was ignored, one line each.
    """

    robot_name: str
    xml: str
    joints: dict[str, UrdfJoint]
    links: tuple[str, ...]
    root: str
    warnings: tuple[str, ...]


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


def _root_element(text) -> ET.Element:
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
    return root


def _warnings(root: ET.Element) -> list[str]:
    """What the kinematic model leaves out, one line per kind of element."""
    out: list[str] = []
    top = Counter(el.tag for el in root if el.tag not in ("link", "joint"))
    for tag, n in sorted(top.items()):
        out.append(f"<{tag}> ignored ({n} element{'s' if n > 1 else ''}): kinematics only")
    parts: Counter = Counter()
    meshes: list[str] = []
    for link in root.findall("link"):
        for el in link:
            parts[el.tag] += 1
        for mesh in link.iter("mesh"):
            meshes.append(mesh.get("filename", ""))
    for tag, n in sorted(parts.items()):
        out.append(f"link <{tag}> ignored ({n} element{'s' if n > 1 else ''}): kinematics only")
    files = list(dict.fromkeys(meshes))
    if files:
        shown = ", ".join(repr(m) for m in files[:3]) + (" ..." if len(files) > 3 else "")
        out.append(f"{len(files)} mesh file{'s' if len(files) > 1 else ''} not opened "
                   f"({len(meshes)} reference{'s' if len(meshes) > 1 else ''}): {shown}")
    extra: Counter = Counter()
    for jel in root.findall("joint"):
        for el in jel:
            if el.tag not in ("parent", "child", "origin", "axis", "limit", "mimic"):
                extra[el.tag] += 1
        lel = jel.find("limit")
        if lel is not None and lel.get("effort") is not None:
            extra["limit effort"] += 1
    for tag, n in sorted(extra.items()):
        label = "limit effort" if tag == "limit effort" else f"<{tag}>"
        out.append(f"joint {label} ignored ({n} joint{'s' if n > 1 else ''})")
    return out


def read_urdf(text: str) -> UrdfDocument:
    """Validate URDF text and rebuild it with the kinematic elements only.

    Raises :class:`UrdfError` saying why (the joint and the field, e.g.
    ``joint 'elbow' (revolute) has no <limit lower=... upper=...>``).
    """
    root = _root_element(text)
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

    joints: dict[str, UrdfJoint] = {}
    parent_of: dict[str, str] = {}
    elements: dict[str, ET.Element] = {}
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
        elements[jname] = new
        ET.SubElement(new, "parent", {"link": parent})
        ET.SubElement(new, "child", {"link": child})
        ET.SubElement(new, "origin", {"xyz": " ".join(repr(v) for v in xyz),
                                      "rpy": " ".join(repr(v) for v in rpy)})
        if jtype == "fixed":
            new.set("type", "fixed")
            joints[jname] = UrdfJoint(jname, "fixed", 0.0, 0.0, 0.0, parent, child)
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
            limit_attrs = {}
        else:
            if lel is None:
                raise UrdfError(f"{what} ({jtype}) has no <limit lower=... upper=...> "
                                "(field limit.lower / limit.upper)")
            lower = _attr_float(lel, "lower", f"{what} limit")
            upper = _attr_float(lel, "upper", f"{what} limit")
            if lower is None or upper is None:
                missing = "limit.lower" if lower is None else "limit.upper"
                raise UrdfError(f"{what} ({jtype}) <limit> needs both lower and upper "
                                f"(field {missing} is missing)")
            if not lower < upper:
                raise UrdfError(f"{what} has lower limit {lower} >= upper limit {upper}")
            limit_attrs = {"lower": repr(lower), "upper": repr(upper)}
        new.set("type", jtype)
        ET.SubElement(new, "limit", {
            **limit_attrs, "velocity": repr(vel if math.isfinite(vel) else 1e9),
            "effort": "1e9"})
        mimic = None
        mel = jel.find("mimic")
        if mel is not None:
            leader = mel.get("joint")
            if not leader:
                raise UrdfError(f"{what} <mimic> names no joint (field mimic.joint)")
            mult = _attr_float(mel, "multiplier", f"{what} mimic")
            off = _attr_float(mel, "offset", f"{what} mimic")
            mult = 1.0 if mult is None else mult
            off = 0.0 if off is None else off
            if mult == 0.0:
                raise UrdfError(f"{what} <mimic> has multiplier 0 (a fixed joint is type "
                                "\"fixed\")")
            mimic = (leader, mult, off)
        joints[jname] = UrdfJoint(jname, jtype, lower, upper, vel, parent, child, mimic)
    if n_moving == 0:
        raise UrdfError("URDF has no movable joint (revolute, prismatic or continuous)")
    if n_moving > MAX_JOINTS:
        raise UrdfError(f"URDF has {n_moving} movable joints, more than the {MAX_JOINTS} allowed")
    _check_mimics(joints, elements)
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
    return UrdfDocument(robot_name, ET.tostring(out_root, encoding="unicode"), joints,
                        tuple(link_names), roots[0], tuple(_warnings(root)))


def _check_mimics(joints: dict[str, UrdfJoint], elements: dict[str, ET.Element]) -> None:
    for j in joints.values():
        if j.mimic is None:
            continue
        leader_name, mult, off = j.mimic
        what = f"joint {j.name!r}"
        leader = joints.get(leader_name)
        if leader is None:
            raise UrdfError(f"{what} mimics joint {leader_name!r}, which is not defined "
                            "(field mimic.joint)")
        if leader.kind == "fixed":
            raise UrdfError(f"{what} mimics the fixed joint {leader_name!r}")
        if leader.mimic is not None:
            raise UrdfError(f"{what} mimics {leader_name!r}, itself a mimic joint (of "
                            f"{leader.mimic[0]!r}); mimic the leader directly")
        if (leader.kind == "prismatic") != (j.kind == "prismatic"):
            raise UrdfError(f"{what} ({j.kind}) mimics {leader_name!r} ({leader.kind}): "
                            "a mimic joint and its leader must both be revolute or both "
                            "prismatic")
        if leader.kind == "continuous" or j.kind == "continuous":
            raise UrdfError(f"{what}: mimic relations with continuous joints are not "
                            "supported")
        ET.SubElement(elements[j.name], "mimic", {"joint": leader_name,
                                                  "multiplier": repr(mult),
                                                  "offset": repr(off)})


def sanitize_urdf(text: str) -> tuple[str, str, dict[str, UrdfJoint]]:
    """(robot name, kinematic-only XML, joints by name) of :func:`read_urdf` (older form)."""
    doc = read_urdf(text)
    return doc.robot_name, doc.xml, doc.joints
