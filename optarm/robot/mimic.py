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

import math
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Sequence

import pinocchio as pin

from optarm.errors import URDFError, URDFWarning
from optarm.symbolic import Joint

__all__ = ["mimic_text", "check_mimics", "MAX_MULTIPLIER"]

MAX_MULTIPLIER = 1e6
"""The largest multiplier (and offset), in absolute value, of a followed ``<mimic>``: beyond
it the mass matrix (AᵀMA, multiplier squared) and the torques lose their digits or overflow."""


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


def check_mimics(path: str, joints: Sequence[Joint]) -> None:
    """Refuse mimic multipliers that overflow; warn of mimic limits the model does not impose.

    A mimic joint θ = k·θ_s + b has no coordinate of its own, and its own limits are not
    imposed (as in Pinocchio): IK, the tick and trajectories keep its source θ_s within the
    source's limits only. Where those carry the mimic joint beyond its own limits, one
    `URDFWarning` names the joints and both ranges. (Imposing them on the source instead would
    freeze published grippers whose mimic limits contradict their sources', e.g. the PR2's
    parallel finger joints: multiplier −1, both ranges [0, 0.548].)

    Raises:
        URDFError: a multiplier or offset that is not finite or beyond `MAX_MULTIPLIER`.
    """
    by_name = {j.name: j for j in joints}
    beyond = []
    for joint in joints:
        mimic = joint.mimic
        if mimic is None:
            continue
        k, b = mimic.multiplier, mimic.offset
        if not (math.isfinite(k) and math.isfinite(b)) or abs(k) > MAX_MULTIPLIER \
                or abs(b) > MAX_MULTIPLIER:
            raise URDFError(path, f"the <mimic> of joint '{joint.name}' has multiplier {k:g} "
                            f"and offset {b:g}; optarm follows multipliers and offsets within "
                            f"±{MAX_MULTIPLIER:g} (beyond, the dynamics overflow)")
        source = by_name[mimic.joint]
        if not joint.lower < joint.upper or not math.isfinite(source.upper - source.lower):
            continue   # (no limits written, or a continuous source)
        reach = sorted((k * source.lower + b, k * source.upper + b))
        slack = 1e-9 * max(1.0, joint.upper - joint.lower)
        if reach[0] < joint.lower - slack or reach[1] > joint.upper + slack:
            sign = "+" if b >= 0 else "−"
            beyond.append(f"'{joint.name}' = {k:g}·'{source.name}' {sign} {abs(b):g} reaches "
                          f"[{reach[0]:.6g}, {reach[1]:.6g}], its own limits [{joint.lower:g}, "
                          f"{joint.upper:g}]")
    if beyond:
        shown = "; ".join(beyond[:3]) + (f"; and {len(beyond) - 3} more" if len(beyond) > 3
                                         else "")
        warnings.warn(URDFWarning(f"{path}: the limits of mimic joints are not imposed (only "
                                  f"their sources' are): {shown}."), stacklevel=4)
