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
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from optarm.errors import MissingDependency, UnsupportedJointError, URDFError, URDFWarning
from optarm.robot.checks import (
    MAX_DISTANCE,
    URDF_JOINT_TYPES,
    check_mjcf_size,
    check_urdf_text,
)
from optarm.robot.console import parser_console, parser_reason
from optarm.robot.mimic import check_mimics, mimic_text
from optarm.symbolic import Body, Frame, Joint, Mimic

__all__ = ["JointTree", "read_urdf", "read_mjcf", "check_urdf_text", "read_tree",
           "URDF_JOINT_TYPES", "is_urdf_text"]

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
        pinocchio_model: Pinocchio's model (locked joints removed; mimic joints as Pinocchio's
            mimic joints, so its nq is optarm's), for tests and peers.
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
    end = text.rstrip("\x00 \t\r\n")
    if "\x00" in text[len(end):]:   # (trailing NUL bytes, as pybullet's files have: dropped)
        text = end
    check_urdf_text(path, text)
    model = _parsed(path, "the URDF parser refused it", lambda: pin.buildModelFromXML(text))
    return _tree(path, model, locked_joints, text, _mimic_model(path, text, model, locked_joints))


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
    check_mjcf_size(path)
    model = _parsed(path, "the MJCF parser refused it", lambda: pin.buildModelFromMJCF(path))
    return _tree(path, model, locked_joints, None)


def _tree(path: str, model: pin.Model, locked_joints: Sequence[str], urdf: str | None,
          mimic_model: pin.Model | None = None) -> JointTree:
    """The tree of `model` (every joint moving), its mimic joints read from `mimic_model`.

    `mimic_model` (Pinocchio's parse with mimic joints, one coordinate per independent joint)
    becomes the reference model.
    """
    if locked_joints:
        unknown = [j for j in locked_joints if not model.existJointName(j)]
        if unknown:
            raise URDFError(path, f"cannot lock unknown joints {unknown}")
        model = _locked(model, locked_joints)
        mimic_model = None if mimic_model is None else _locked(mimic_model, locked_joints)
    if model.nv == 0:
        raise URDFError(path, "the robot has no moving joint")
    joints, bodies, frames = read_tree(model, path)
    if mimic_model is not None:
        joints = _with_mimics(joints, mimic_model)
        check_mimics(path, joints)
    _warn_massless(path, joints, bodies)
    return JointTree(model.name, tuple(joints), tuple(bodies), tuple(frames),
                     model if mimic_model is None else mimic_model, urdf)


def _mimic_model(path: str, text: str, model: pin.Model,
                 locked_joints: Sequence[str]) -> pin.Model | None:
    """Pinocchio's model with the mimic joints it follows (None: none, or it cannot)."""
    if locked_joints:
        unknown = [j for j in locked_joints if not model.existJointName(j)]
        if unknown:
            raise URDFError(path, f"cannot lock unknown joints {unknown}")
    mimic = mimic_text(path, text, model, locked_joints)
    if mimic is None:
        return None
    try:
        return _parsed(path, "", lambda: pin.buildModelFromXML(mimic, mimic=True))
    except URDFError as error:
        warnings.warn(URDFWarning(f"{path}: Pinocchio's parser cannot follow its <mimic> "
                                  f"joints ({error.reason.removeprefix(': ')}); they move as "
                                  "independent joints (q counts them)."), stacklevel=4)
        return None


def _locked(model: pin.Model, names: Sequence[str]) -> pin.Model:
    return pin.buildReducedModel(model, [model.getJointId(j) for j in names], pin.neutral(model))


def _with_mimics(joints: list[Joint], mimic_model: pin.Model) -> list[Joint]:
    """`joints` with the `Mimic` of each joint Pinocchio's mimic model has as one."""
    independent = {}
    for i in range(1, mimic_model.njoints):
        if mimic_model.joints[i].shortname() != "JointModelMimic":
            independent[mimic_model.joints[i].idx_q] = mimic_model.names[i]
    out = []
    for joint in joints:
        model_joint = mimic_model.joints[mimic_model.getJointId(joint.name)]
        if model_joint.shortname() != "JointModelMimic":
            out.append(joint)
            continue
        mimic = model_joint.extract()
        out.append(replace(joint, mimic=Mimic(independent[model_joint.idx_q],
                                              float(mimic.scaling), float(mimic.offset))))
    return out


def _warn_massless(path: str, joints: list[Joint], bodies: list[Body]) -> None:
    massless = [j.name for j, b in zip(joints, bodies, strict=True) if b.mass <= 0]
    if len(massless) == len(joints):
        warnings.warn(URDFWarning(f"{path}: no moving link has mass: the mass matrix is singular, "
                                  "so forward dynamics and simulation are undefined (kinematics "
                                  "and IK are fine)."), stacklevel=3)
    elif massless:
        warnings.warn(URDFWarning(f"{path}: the links moved by joints {massless} have no mass; "
                                  "check their <inertial> tags."), stacklevel=3)
