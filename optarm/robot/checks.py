"""Checks of a robot file before any parser builds from it.

What no model can use is refused by name (the link or joint); what a model can use but is odd
gets one `URDFWarning`. Parsers are not robust to everything: Pinocchio's overflows its stack
on deeply nested or huge files, and urdfdom accepts numbers no model can use.
`optarm.robot.urdf` runs these first.
"""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET

import numpy as np

from optarm.errors import UnsupportedJointError, URDFError, URDFWarning

__all__ = ["check_urdf_text", "check_mjcf_size", "is_number", "URDF_JOINT_TYPES", "MAX_ELEMENTS",
           "MAX_DISTANCE", "MAX_MASS", "MAX_INERTIA"]

URDF_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed")
"""The URDF joint types optarm models."""

MAX_ELEMENTS = 1000
"""The most links and joints (each) a robot file may have: larger ones are refused before any
parser runs (Pinocchio's parser overflows its stack on some 10 000-joint files; published
humanoids have ~100)."""

MAX_DISTANCE = 1e6
"""The largest placement coordinate [m] a robot file may give (larger ones overflow the
products of the dynamics)."""
MAX_MASS = 1e9
MAX_INERTIA = 1e12
"""The largest mass [kg] and inertia entry [kg·m²] read: beyond them the mass matrix of a
robot MAX_DISTANCE long overflows (a mass of 1e308 loaded, and M(q) was inf)."""


def check_urdf_text(path: str, text: str) -> None:
    """Check a URDF before any parser builds from it.

    Refuses, naming the link or joint: malformed XML, more than `MAX_ELEMENTS` links or joints,
    unsupported joint types, a link tree that is not a tree (two parents, a loop, several
    roots, a joint naming a missing link), a zero or non-finite joint axis, crossed or
    non-finite position limits, origins that are not finite numbers within `MAX_DISTANCE`, and
    masses or inertias no model can use (not numbers, NaN or infinite, a negative mass).

    Warns (one `URDFWarning` naming the links) of inertias that are finite but physically
    inconsistent (a negative principal moment, or one above the sum of the others: CAD exports
    and placeholder inertias of sensor links often are): kinematics and IK do not use them, the
    dynamics use them as given (as Pinocchio does). Refuses ``<mimic>`` multipliers and
    offsets that are not finite numbers (the rest of a ``<mimic>`` is `optarm.robot.mimic`'s).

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
    mimic = joint.find("mimic")
    for attribute in ("multiplier", "offset"):
        text = None if mimic is None else mimic.get(attribute)
        if text is not None and not (is_number(text) and np.isfinite(float(text))):
            raise URDFError(path, f"joint '{name}' mimics '{mimic.get('joint')}' with "
                            f"{attribute}=\"{text}\": it must be a finite number")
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
        bounds = [float(limit.get(side, "0")) if is_number(limit.get(side, "0")) else np.nan
                  for side in ("lower", "upper")]
        if not np.isfinite(bounds).all() or bounds[0] > bounds[1]:
            raise URDFError(path, f"joint '{name}' has the limits lower={limit.get('lower')}, "
                            f"upper={limit.get('upper')}: they must be numbers with lower <= upper")


def is_number(text: str) -> bool:
    """Whether `text` reads as a float (NaN and infinities included).

    Args:
        text: an attribute's text (None reads as no number).

    Returns:
        True when ``float(text)`` succeeds.
    """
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
        value = float(text) if is_number(text) else np.nan
        if not np.isfinite(value) or value < 0 or value > MAX_MASS:
            raise URDFError(path, f"link '{name}' has the mass \"{text}\": it must be a finite "
                            f"number in [0, {MAX_MASS:g}] kg")
    tensor = inertial.find("inertia")
    if tensor is not None:
        keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
        texts = [tensor.get(k, "0") for k in keys]
        if not all(is_number(t) and np.isfinite(float(t)) and abs(float(t)) <= MAX_INERTIA
                   for t in texts):
            raise URDFError(path, f"link '{name}' has an inertia that is not six finite numbers "
                            f"of at most {MAX_INERTIA:g} kg·m²")
        xx, xy, xz, yy, yz, zz = (float(t) for t in texts)
        moments = np.linalg.eigvalsh(np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]))
        slack = 1e-9 * max(1.0, float(np.abs(moments).max()))
        if moments[0] < -slack or moments[0] + moments[1] < moments[2] - slack:
            return False
    return True



def check_mjcf_size(path: str) -> None:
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


