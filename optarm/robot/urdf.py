"""Reading a robot file: Pinocchio's parsers read it, optarm takes the joint tree from it.

A URDF (a file or a string), a xacro file (expanded by the ``xacro`` package, arguments
passable) or a MuJoCo MJCF file. Pinocchio is used only as a parser here (a well-kept one);
the kinematics and dynamics are optarm's own symbolic expressions, built from the `Joint`,
`Body` and `Frame` records this module returns. What the parsers print on the console (urdfdom
writes its errors to the process's stderr) is captured and becomes part of optarm's message.
"""

from __future__ import annotations

import os
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from optarm.errors import MissingDependency, UnsupportedJointError, URDFError, URDFWarning
from optarm.robot.console import parser_console, parser_reason
from optarm.symbolic import Body, Frame, Joint

__all__ = ["JointTree", "read_urdf", "read_mjcf", "check_urdf_text", "read_tree",
           "URDF_JOINT_TYPES", "is_urdf_text"]

URDF_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed")
"""The URDF joint types optarm models."""

MAX_ELEMENTS = 1000
"""The most links and joints (each) a robot file may have: larger ones are refused before any
parser runs (Pinocchio's parser overflows its stack on some 10 000-joint files; published
humanoids have ~100)."""

MAX_DISTANCE = 1e6
"""The largest placement coordinate [m] a robot file may give (larger ones overflow the
products of the dynamics)."""

# Pinocchio joint models (by short name) -> optarm joint kind.
_PIN_KINDS = {
    **{f"JointModelR{a}": "revolute" for a in "XYZ"},
    "JointModelRevoluteUnaligned": "revolute",
    **{f"JointModelRUB{a}": "continuous" for a in "XYZ"},
    "JointModelRevoluteUnboundedUnaligned": "continuous",
    **{f"JointModelP{a}": "prismatic" for a in "XYZ"},
    "JointModelPrismaticUnaligned": "prismatic",
}


@dataclass(frozen=True)
class JointTree:
    """What a URDF holds for optarm: the tree, and Pinocchio's model of it (the reference).

    Attributes:
        name: the URDF's robot name.
        joints, bodies, frames: the moving joints (q order), their bodies, every named frame.
        pinocchio_model: Pinocchio's model (locked joints removed), for tests and peers.
    """

    name: str
    joints: tuple[Joint, ...]
    bodies: tuple[Body, ...]
    frames: tuple[Frame, ...]
    pinocchio_model: pin.Model
    urdf: str | None = None
    """The URDF text it was read from (expanded for xacro; None for MJCF)."""


def is_urdf_text(source: object) -> bool:
    """Whether `source` is URDF text rather than a path: it starts with "<" (after a BOM)."""
    return isinstance(source, str) and source.lstrip("\ufeff \t\r\n").startswith("<")


def check_urdf_text(path: str, text: str, locked_joints: Sequence[str] = ()) -> None:
    """Check a URDF before any parser builds from it.

    Refuses, naming the link or joint: malformed XML, more than `MAX_ELEMENTS` links or joints,
    unsupported joint types, a link tree that is not a tree (two parents, a loop, several
    roots, a joint naming a missing link), a zero or non-finite joint axis, crossed or
    non-finite position limits, origins that are not finite numbers within `MAX_DISTANCE`, and
    masses or inertias no model can use (not numbers, NaN or infinite, a negative mass).

    Warns (one `URDFWarning` naming the links) of inertias that are finite but physically
    inconsistent (a negative principal moment, or one above the sum of the others: CAD exports
    and placeholder inertias of sensor links often are): kinematics and IK do not use them, the
    dynamics use them as given (as Pinocchio does). Warns of ``<mimic>`` joints not in
    `locked_joints`, which optarm moves as independent joints (q counts them).

    Raises:
        URDFError: the reason, naming the link or joint.
        UnsupportedJointError: a joint type optarm does not model.
    """
    try:
        root = ET.fromstring(text.lstrip("\ufeff"))
    except ET.ParseError as error:
        line, column = error.position
        raise URDFError(path, f"malformed XML at line {line}, column {column}") from None
    if root.tag != "robot":
        raise URDFError(path, f"the root element is <{root.tag}>, expected <robot>")
    for tag in ("link", "joint"):
        count = len(root.findall(tag))
        if count > MAX_ELEMENTS:
            raise URDFError(path, f"it has {count} {tag}s; optarm reads robots of at most "
                            f"{MAX_ELEMENTS} links and {MAX_ELEMENTS} joints")
    for joint in root.findall("joint"):
        kind = joint.get("type", "")
        if kind not in URDF_JOINT_TYPES:
            raise UnsupportedJointError(path, joint.get("name", "?"), kind)
    _check_tree(path, root)
    for joint in root.findall("joint"):
        _check_joint(path, joint)
    for link in root.findall("link"):
        for tag in ("collision", "visual"):
            for element in link.findall(tag):
                _check_origin(path, element, f"link '{link.get('name')}' {tag}")
    inconsistent = [link.get("name") for link in root.findall("link")
                    if not _check_inertial(path, link)]
    if inconsistent:
        shown = ", ".join(f"'{n}'" for n in inconsistent[:5]) + (
            f" and {len(inconsistent) - 5} more" if len(inconsistent) > 5 else "")
        warnings.warn(URDFWarning(
            f"{path}: the inertias of links {shown} are physically inconsistent (a negative "
            "principal moment, or one above the sum of the others); kinematics and IK do not "
            "use them, the dynamics use them as given."), stacklevel=3)
    mimics = [j.get("name", "?") for j in root.findall("joint")
              if j.find("mimic") is not None and j.get("name") not in locked_joints]
    if mimics:
        warnings.warn(URDFWarning(
            f"{path}: joints {mimics} mimic others; optarm moves them as independent joints "
            "(q counts them): lock them (locked_joints=...) or drive them yourself."),
            stacklevel=3)


def _numbers(path: str, element, attribute: str, count: int, where: str) -> np.ndarray:
    text = element.get(attribute, "")
    try:
        values = np.array([float(v) for v in text.split()])
    except ValueError:
        values = np.array([])
    if values.shape != (count,) or not np.isfinite(values).all():
        raise URDFError(path, f"{where}: {attribute}=\"{text}\" must be {count} finite numbers")
    return values


def _check_origin(path: str, element, where: str) -> None:
    origin = element.find("origin")
    if origin is None:
        return
    for attribute in ("xyz", "rpy"):
        if origin.get(attribute) is not None:
            values = _numbers(path, origin, attribute, 3, f"{where} origin")
            if attribute == "xyz" and np.abs(values).max() > MAX_DISTANCE:
                raise URDFError(path, f"{where} origin: xyz=\"{origin.get('xyz')}\" is beyond "
                                f"{MAX_DISTANCE:g} m")


def _check_tree(path: str, root) -> None:
    links = [link.get("name") for link in root.findall("link")]
    if not links:
        raise URDFError(path, "it defines no link")
    if len(set(links)) != len(links):
        twice = sorted({n for n in links if links.count(n) > 1})
        raise URDFError(path, f"links {twice} are defined twice")
    parent_of: dict[str, str] = {}
    for joint in root.findall("joint"):
        name = joint.get("name", "?")
        parent, child = joint.find("parent"), joint.find("child")
        if parent is None or child is None:
            raise URDFError(path, f"joint '{name}' needs a <parent link> and a <child link>")
        p, c = parent.get("link"), child.get("link")
        for link in (p, c):
            if link not in links:
                raise URDFError(path, f"joint '{name}' names the link '{link}', which the URDF "
                                "does not define")
        if c in parent_of:
            raise URDFError(path, f"link '{c}' has two parents ('{parent_of[c]}' and '{p}'): "
                            "a URDF is a tree, one parent per link")
        parent_of[c] = p
    roots = [link for link in links if link not in parent_of]
    if len(roots) != 1:
        where = f"roots {roots}" if roots else "no root (every link has a parent: a loop)"
        raise URDFError(path, f"the links form {where}; a URDF has exactly one root link")
    for link in links:  # with one parent each and one root, a loop shows as a long walk
        seen, current = set(), link
        while current in parent_of:
            if current in seen:
                raise URDFError(path, f"the link '{link}' is on a kinematic loop; a URDF is a "
                                "tree (close loops with constraints, not joints)")
            seen.add(current)
            current = parent_of[current]


def _check_joint(path: str, joint) -> None:
    name, kind = joint.get("name", "?"), joint.get("type", "")
    _check_origin(path, joint, f"joint '{name}'")
    if kind == "fixed":
        return
    axis_element = joint.find("axis")
    if axis_element is not None:
        axis = _numbers(path, axis_element, "xyz", 3, f"joint '{name}' axis")
        if np.linalg.norm(axis) < 1e-6:
            raise URDFError(path, f"joint '{name}' has a zero axis {axis.tolist()}; give it a "
                            "direction")
    limit = joint.find("limit")
    if limit is not None and kind in ("revolute", "prismatic"):
        bounds = [float(limit.get(side, "0")) if _is_number(limit.get(side, "0")) else np.nan
                  for side in ("lower", "upper")]
        if not np.isfinite(bounds).all() or bounds[0] > bounds[1]:
            raise URDFError(path, f"joint '{name}' has the limits lower={limit.get('lower')}, "
                            f"upper={limit.get('upper')}: they must be numbers with lower <= upper")


def _is_number(text: str) -> bool:
    try:
        float(text)
    except (TypeError, ValueError):
        return False
    return True


def _check_inertial(path: str, link) -> bool:
    """Refuse what no model can use; False for a finite but inconsistent inertia."""
    inertial = link.find("inertial")
    if inertial is None:
        return True
    name = link.get("name")
    _check_origin(path, inertial, f"link '{name}' inertial")
    mass = inertial.find("mass")
    if mass is not None:
        text = mass.get("value", "")
        value = float(text) if _is_number(text) else np.nan
        if not np.isfinite(value) or value < 0:
            raise URDFError(path, f"link '{name}' has the mass \"{text}\": it must be a finite "
                            "number >= 0")
    tensor = inertial.find("inertia")
    if tensor is not None:
        keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
        texts = [tensor.get(k, "0") for k in keys]
        if not all(_is_number(t) and np.isfinite(float(t)) for t in texts):
            raise URDFError(path, f"link '{name}' has an inertia that is not six finite numbers")
        xx, xy, xz, yy, yz, zz = (float(t) for t in texts)
        moments = np.linalg.eigvalsh(np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]))
        slack = 1e-9 * max(1.0, float(np.abs(moments).max()))
        if moments[0] < -slack or moments[0] + moments[1] < moments[2] - slack:
            return False
    return True


def read_tree(model: pin.Model, path: str) -> tuple[list[Joint], list[Body], list[Frame]]:
    """Joints, bodies and frames of a Pinocchio model, in optarm's terms."""
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    joints, bodies = [], []
    for i in range(1, model.njoints):
        short = model.joints[i].shortname()
        kind = _PIN_KINDS.get(short)
        if kind is None or model.joints[i].nv != 1:
            raise UnsupportedJointError(path, model.names[i], short.removeprefix("JointModel"))
        S = np.array(data.joints[i].S).reshape(6)
        axis = S[0:3] if kind == "prismatic" else S[3:6]
        placement = model.jointPlacements[i]
        iq, iv = model.joints[i].idx_q, model.joints[i].idx_v
        if kind == "continuous":
            lower, upper = -np.inf, np.inf
        else:
            lower = float(model.lowerPositionLimit[iq])
            upper = float(model.upperPositionLimit[iq])
        _check_parsed(path, model, i, axis, lower, upper)
        joints.append(Joint(
            name=model.names[i], kind=kind, parent=model.parents[i] - 1,
            rotation=np.array(placement.rotation), translation=np.array(placement.translation),
            axis=axis / np.linalg.norm(axis), lower=lower, upper=upper,
            velocity_limit=float(model.velocityLimit[iv]),
            effort_limit=float(model.effortLimit[iv]),
        ))
        inertia = model.inertias[i]
        bodies.append(Body(mass=float(inertia.mass), com=np.array(inertia.lever),
                           inertia=np.array(inertia.inertia)))
    frames, seen = [], set()
    # Body frames first, so that a link wins over a joint of the same name.
    ordered = sorted(model.frames, key=lambda f: f.type != pin.FrameType.BODY)
    for f in ordered:
        if f.name in seen:
            continue
        seen.add(f.name)
        frames.append(Frame(name=f.name, joint=int(f.parentJoint) - 1,
                            rotation=np.array(f.placement.rotation),
                            translation=np.array(f.placement.translation)))
    index = {f.name: i for i, f in enumerate(model.frames)}
    frames.sort(key=lambda f: index[f.name])
    return joints, bodies, frames


def _check_parsed(path: str, model: pin.Model, i: int, axis: np.ndarray, lower: float,
                  upper: float) -> None:
    """What every format's parsed joint and body must satisfy (URDF text is checked before)."""
    name = model.names[i]
    if not np.isfinite(axis).all() or np.linalg.norm(axis) < 1e-9:
        raise URDFError(path, f"joint '{name}' has a zero or non-finite axis {axis.tolist()}")
    if np.isnan([lower, upper]).any() or lower > upper:
        raise URDFError(path, f"joint '{name}' has limits lower {lower} > upper {upper}")
    inertia = model.inertias[i]
    values = np.r_[inertia.mass, np.ravel(inertia.lever), np.ravel(inertia.inertia)]
    if not np.isfinite(values).all() or inertia.mass < 0:
        raise URDFError(path, f"the body moved by joint '{name}' has a negative or non-finite "
                        f"mass or inertia (mass {inertia.mass})")
    reach = np.abs(np.r_[np.ravel(inertia.lever), np.ravel(model.jointPlacements[i].translation)])
    if reach.max() > MAX_DISTANCE:
        raise URDFError(path, f"joint '{name}' or its body is placed beyond {MAX_DISTANCE:g} m")


def read_urdf(source: str | os.PathLike, locked_joints: Sequence[str] = (),
              xacro_args: Mapping[str, str] | None = None) -> JointTree:
    """Read a URDF file, URDF text or a xacro file into a `JointTree`.

    Args:
        source: a ``.urdf`` path, URDF text (starting with "<"), or a ``.xacro`` path (expanded
            with the ``xacro`` package).
        locked_joints: joint names to fix at their neutral value (e.g. gripper fingers).
        xacro_args: xacro arguments (``name:=value``) for a ``.xacro`` file.

    Raises:
        URDFError: the file is missing, malformed (with the parser's own reason), locks
            unknown joints or has no moving joint; xacro refused the file or its arguments.
        UnsupportedJointError: a joint type other than revolute, continuous, prismatic or fixed.
        MissingDependency: a ``.xacro`` file without the ``xacro`` package.
    """
    if is_urdf_text(source):
        path, text = "<string>", str(source)
    else:
        path = str(source)
        if not os.path.isfile(path):
            raise URDFError(path, "no such file")
        if path.endswith(".xacro"):
            text = _expand_xacro(path, xacro_args or {})
        else:
            if xacro_args:
                raise URDFError(path, "xacro arguments apply to .xacro files only")
            try:
                text = Path(path).read_text()
            except (OSError, UnicodeDecodeError) as error:
                raise URDFError(path, str(error)) from None
    text = text.lstrip("\ufeff")
    check_urdf_text(path, text, locked_joints)
    model = _parsed(path, "the URDF parser refused it", lambda: pin.buildModelFromXML(text))
    return _tree(path, model, locked_joints, text)


def _parsed(path: str, refused: str, parse: Callable[[], Any]) -> Any:
    """`parse()` with its console captured; any failure one `URDFError` with its reason.

    Parsers raise bare RuntimeError, ValueError, XacroException, NameError, ...: all of them
    are the file's fault here.
    """
    with parser_console() as console:
        try:
            return parse()
        except Exception as error:  # noqa: BLE001 - see above
            failure = error
    raise URDFError(path, f"{refused}: {parser_reason(failure, console)}") from None


def _expand_xacro(path: str, arguments: Mapping[str, str]) -> str:
    """The URDF text of a xacro file (its includes and $(find ...) resolved by xacro)."""
    try:
        import xacro
    except ImportError:
        raise MissingDependency("xacro", "robots", "Reading a .xacro file") from None
    mappings = {str(k): str(v) for k, v in arguments.items()}
    return _parsed(path, "xacro could not expand it",
                   lambda: xacro.process_file(path, mappings=mappings)).toxml()


def read_mjcf(path: str | os.PathLike, locked_joints: Sequence[str] = ()) -> JointTree:
    """Read a MuJoCo MJCF file (Pinocchio's MJCF parser) into a `JointTree`.

    Hinge and slide joints become revolute and prismatic joints (their ``range`` the limits),
    bodies and sites become frames. Free, ball and other joints are refused by name.

    Raises:
        URDFError: the file is missing or malformed, or its model has no moving joint, a zero
            axis, a negative or non-finite mass or inertia, or a placement beyond
            `MAX_DISTANCE` (naming the joint).
        UnsupportedJointError: a joint other than hinge or slide.
    """
    path = str(path)
    if not os.path.isfile(path):
        raise URDFError(path, "no such file")
    _check_mjcf_size(path)
    model = _parsed(path, "the MJCF parser refused it", lambda: pin.buildModelFromMJCF(path))
    return _tree(path, model, locked_joints, None)


def _check_mjcf_size(path: str) -> None:
    """Refuse an MJCF of more than `MAX_ELEMENTS` bodies or joints, or nested deeper.

    Before Pinocchio's parser runs, which recurses once per nesting level.
    """
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as error:
        raise URDFError(path, f"malformed XML ({error})") from None
    for tag in ("body", "joint"):
        count = sum(1 for _ in root.iter(tag))
        if count > MAX_ELEMENTS:
            raise URDFError(path, f"it has {count} <{tag}> elements; optarm reads robots of at "
                            f"most {MAX_ELEMENTS} bodies and {MAX_ELEMENTS} joints")
    depth, stack = 0, [(root, 1)]
    while stack:
        element, level = stack.pop()
        depth = max(depth, level)
        if depth > MAX_ELEMENTS:
            raise URDFError(path, f"its elements nest deeper than {MAX_ELEMENTS} levels")
        stack.extend((child, level + 1) for child in element)


def _tree(path: str, model: pin.Model, locked_joints: Sequence[str],
          urdf: str | None) -> JointTree:
    if locked_joints:
        unknown = [j for j in locked_joints if not model.existJointName(j)]
        if unknown:
            raise URDFError(path, f"cannot lock unknown joints {unknown}")
        ids = [model.getJointId(j) for j in locked_joints]
        model = pin.buildReducedModel(model, ids, pin.neutral(model))
    if model.nv == 0:
        raise URDFError(path, "the robot has no moving joint")
    joints, bodies, frames = read_tree(model, path)
    _warn_massless(path, joints, bodies)
    return JointTree(model.name, tuple(joints), tuple(bodies), tuple(frames), model, urdf)


def _warn_massless(path: str, joints: list[Joint], bodies: list[Body]) -> None:
    massless = [j.name for j, b in zip(joints, bodies, strict=True) if b.mass <= 0]
    if len(massless) == len(joints):
        warnings.warn(URDFWarning(f"{path}: no moving link has mass: the mass matrix is singular, "
                                  "so forward dynamics and simulation are undefined (kinematics "
                                  "and IK are fine)."), stacklevel=3)
    elif massless:
        warnings.warn(URDFWarning(f"{path}: the links moved by joints {massless} have no mass; "
                                  "check their <inertial> tags."), stacklevel=3)
