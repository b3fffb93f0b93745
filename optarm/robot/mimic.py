"""URDF ``<mimic>`` joints: the ones optarm follows as dependent coordinates, and the others.

A mimic joint moves as θ = multiplier · θ_joint + offset and has no coordinate of its own
(`optarm.symbolic.SymbolicModel`). The reference is Pinocchio's mimic model
(``buildModelFromXML(text, mimic=True)``), which follows a mimic joint when the joint it names
is an independent moving joint that comes before it in the tree, of the same configuration
size. A tag on a fixed joint means nothing (the joint does not move) and is dropped silently.
Published descriptions carry other tags outside that (a name of a joint that does not exist,
a mimic of a mimic, Romeo's fingers following a joint further down the tree): those are set
aside with one `URDFWarning` naming them, and their joints move independently, as every URDF
tool that ignores ``<mimic>`` moves them.
"""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET
from collections.abc import Sequence

import pinocchio as pin

from optarm.errors import URDFError, URDFWarning

__all__ = ["mimic_text"]


def mimic_text(path: str, text: str, model: pin.Model,
               locked_joints: Sequence[str]) -> str | None:
    """The URDF text for Pinocchio's mimic parser, or None when no ``<mimic>`` can be followed.

    Args:
        path: the file, for messages.
        text: the URDF text.
        model: Pinocchio's plain model of it (every joint independent, none locked).
        locked_joints: the joints the robot locks (their tags do not matter).

    Returns:
        `text` itself when every tag can be followed, else the text without the tags set aside
        (warned of); None when no tag is left.

    Raises:
        URDFError: a locked joint that an unlocked one follows (naming both).
    """
    if "<mimic" not in text:
        return None
    root = ET.fromstring(text)
    elements = {j.get("name"): j for j in root.findall("joint")}
    mimics = {name: j.find("mimic") for name, j in elements.items()
              if j.find("mimic") is not None and j.get("type") != "fixed"}
    kept, aside = [], []
    for name, mimic in mimics.items():
        if name in locked_joints:
            continue
        reason = _reason(path, name, mimic, elements, mimics, model, locked_joints)
        if reason is None:
            kept.append(name)
        else:
            aside.append(f"'{name}' ({reason})")
    if aside:
        shown = ", ".join(aside[:4]) + (f" and {len(aside) - 4} more" if len(aside) > 4 else "")
        warnings.warn(URDFWarning(
            f"{path}: optarm cannot follow the <mimic> of joints {shown}; they move as "
            "independent joints (q counts them)."), stacklevel=4)
    if not kept:
        return None
    if len(kept) == len(root.findall("joint/mimic")):
        return text
    for name, joint in elements.items():
        if name not in kept and joint.find("mimic") is not None:
            joint.remove(joint.find("mimic"))
    return ET.tostring(root, encoding="unicode")


def _reason(path: str, name: str, mimic, elements: dict, mimics: dict, model: pin.Model,
            locked_joints: Sequence[str]) -> str | None:
    """Why the tag of joint `name` cannot be followed (None: it can)."""
    source = mimic.get("joint")
    if source not in elements or source == name:
        return f"it names '{source}', no other joint of the file"
    if elements[source].get("type") == "fixed":
        return f"it follows '{source}', a fixed joint"
    if source in mimics:
        return f"it follows '{source}', itself a mimic joint"
    if source in locked_joints:
        raise URDFError(path, f"joint '{name}' mimics '{source}', which is locked: lock "
                        f"'{name}' too")
    continuous = [elements[j].get("type") == "continuous" for j in (name, source)]
    if continuous[0] != continuous[1]:
        return f"it pairs a continuous joint with another kind ('{source}')"
    if model.getJointId(source) > model.getJointId(name):
        return f"it follows '{source}', which comes after it in the tree"
    return None
