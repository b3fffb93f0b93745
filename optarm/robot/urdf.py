"""Reading a URDF: Pinocchio's parser reads the file, optarm takes the joint tree from it.

Pinocchio is used only as a parser here (a well-kept one); the kinematics and dynamics are
optarm's own symbolic expressions, built from the `Joint`, `Body` and `Frame` records this
module returns.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from optarm.errors import UnsupportedJointError, URDFError
from optarm.symbolic import Body, Frame, Joint

__all__ = ["JointTree", "read_urdf", "check_urdf_text", "read_tree", "URDF_JOINT_TYPES"]

URDF_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed")
"""The URDF joint types optarm models."""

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


def check_urdf_text(path: str, text: str) -> None:
    """Reject malformed XML and unsupported joint types with the joint's name."""
    try:
        root = ET.fromstring(text)
    except ET.ParseError as error:
        line, column = error.position
        raise URDFError(path, f"malformed XML at line {line}, column {column}") from None
    if root.tag != "robot":
        raise URDFError(path, f"the root element is <{root.tag}>, expected <robot>")
    for joint in root.findall("joint"):
        kind = joint.get("type", "")
        if kind not in URDF_JOINT_TYPES:
            raise UnsupportedJointError(path, joint.get("name", "?"), kind)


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


def read_urdf(path: str | os.PathLike, locked_joints: Sequence[str] = ()) -> JointTree:
    """Read a URDF file into a `JointTree`.

    Args:
        path: the URDF file.
        locked_joints: joint names to fix at their neutral value (e.g. gripper fingers).

    Raises:
        URDFError: the file is missing, malformed, locks unknown joints or has no moving joint.
        UnsupportedJointError: a joint type other than revolute, continuous, prismatic or fixed.
    """
    path = str(path)
    if not os.path.isfile(path):
        raise URDFError(path, "no such file")
    try:
        text = Path(path).read_text()
    except (OSError, UnicodeDecodeError) as error:
        raise URDFError(path, str(error)) from None
    check_urdf_text(path, text)
    try:
        model = pin.buildModelFromXML(text)
    except Exception as error:  # Pinocchio raises bare RuntimeError/ValueError
        raise URDFError(path, f"the URDF parser refused it: {error}") from None
    if locked_joints:
        unknown = [j for j in locked_joints if not model.existJointName(j)]
        if unknown:
            raise URDFError(path, f"cannot lock unknown joints {unknown}")
        ids = [model.getJointId(j) for j in locked_joints]
        model = pin.buildReducedModel(model, ids, pin.neutral(model))
    if model.nv == 0:
        raise URDFError(path, "the robot has no moving joint")
    joints, bodies, frames = read_tree(model, path)
    return JointTree(model.name, tuple(joints), tuple(bodies), tuple(frames), model)
