"""The errors optarm raises on bad input: one root, specific subclasses carrying data."""

from __future__ import annotations

import inspect
from collections.abc import Sequence
from pathlib import Path

__all__ = [
    "OptarmError",
    "URDFError",
    "UnsupportedJointError",
    "FrameNotFound",
    "RobotNotFound",
    "InputError",
    "ProblemError",
    "SolverNotFound",
    "CompilerError",
    "MissingDependency",
    "PeerError",
    "URDFWarning",
    "SolveWarning",
    "CacheWarning",
    "caller_level",
    "brief",
]


class OptarmError(Exception):
    """Root of every error optarm raises on bad input."""


class URDFError(OptarmError):
    """A robot file (URDF, xacro, MJCF) is missing, unreadable or malformed."""

    def __init__(self, path: str, reason: str):
        self.path = path
        self.reason = reason
        kind = "MJCF file" if path.endswith((".xml", ".mjcf")) else (
            "xacro file" if path.endswith(".xacro") else "URDF")
        super().__init__(f"Cannot read the {kind} '{path}': {reason}")


class UnsupportedJointError(URDFError):
    """A joint type optarm does not model (only revolute, continuous, prismatic, fixed)."""

    def __init__(self, path: str, joint: str, joint_type: str):
        self.joint = joint
        self.joint_type = joint_type
        super().__init__(
            path,
            f"joint '{joint}' has type '{joint_type}'; optarm supports revolute, continuous, "
            "prismatic and fixed joints",
        )


def brief(value: object, limit: int = 80) -> str:
    """``repr(value)`` for a message, cut to about `limit` characters (its length said).

    So that a message never echoes a huge value (a 100 000-character name) whole.
    """
    text = repr(value)
    if len(text) <= limit:
        return text
    return f"{text[:limit]}... ({len(text)} characters)"


def _listing(names: Sequence[str], limit: int = 40) -> str:
    shown = ", ".join(f"'{n}'" for n in names[:limit])
    more = len(names) - limit
    return shown + (f" and {more} more" if more > 0 else "")


class FrameNotFound(OptarmError):
    """A frame name that the robot does not have; `valid` lists the ones it has."""

    def __init__(self, frame: str, valid: Sequence[str]):
        self.frame = frame
        self.valid = list(valid)
        super().__init__(f"The robot has no frame {brief(frame)}. Valid frames: "
                         f"{_listing(self.valid)}.")


class RobotNotFound(OptarmError):
    """A robot name that `load_robot` cannot resolve; `known` lists the ones it can."""

    def __init__(self, name: str, known: Sequence[str], hint: str = ""):
        self.name = name
        self.known = list(known)
        super().__init__(
            f"Unknown robot {brief(name)}. Known robots: {_listing(self.known)}.{hint}"
        )


class InputError(OptarmError, ValueError):
    """A numeric argument of the wrong shape, type or value."""


class ProblemError(OptarmError):
    """A problem or study file that cannot be used as written."""


class SolverNotFound(OptarmError):
    """A solver name that is not in the registry; `available` lists the registered ones."""

    def __init__(self, kind: str, name: str, available: Sequence[str]):
        self.kind = kind
        self.name = name
        self.available = list(available)
        super().__init__(
            f"Unknown {kind} {brief(name)}. Available: {_listing(self.available)}."
        )


class CompilerError(OptarmError):
    """The C compiler is missing or failed."""


class MissingDependency(OptarmError, ImportError):
    """An optional dependency is not installed; the message names the pip extra."""

    def __init__(self, package: str, extra: str, purpose: str):
        self.package = package
        self.extra = extra
        super().__init__(
            f"{purpose} needs the '{package}' package. Install it with: "
            f"pip install 'optarm[{extra}]'"
        )


class PeerError(OptarmError):
    """A peer solver (TRAC-IK, rtb, ...) cannot be set up for this robot as it reads it."""

    def __init__(self, peer: str, robot: str, reason: str):
        self.peer = peer
        self.robot = robot
        self.reason = reason
        super().__init__(f"The '{peer}' peer cannot solve for {robot}: {reason}.")


class URDFWarning(UserWarning):
    """A URDF optarm can use but that looks wrong (e.g. massless moving links)."""


class SolveWarning(UserWarning):
    """A solve or a simulation that did not finish as asked (its result says why, in a status)."""


class CacheWarning(UserWarning):
    """The compile cache cannot be used as configured (optarm falls back and says how)."""


_PACKAGE = str(Path(__file__).parent)


def caller_level() -> int:
    """The `warnings.warn` stacklevel of the first caller outside optarm (from the caller).

    So that a warning points at the user's line whatever depth of optarm raised it.
    """
    frame, level = inspect.currentframe().f_back, 1
    while frame is not None and frame.f_code.co_filename.startswith(_PACKAGE):
        frame, level = frame.f_back, level + 1
    return level
