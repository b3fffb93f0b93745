"""The options of the IK methods: one frozen object per method, validated once.

`ik.solve` hands the keywords its caller gave to the method's options class
(`IKOptions.from_keywords`): each is checked once, here, by one rule per option name; an
option the method does not take is refused by name. The solvers then receive one frozen
object instead of a dozen loose arguments.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from optarm._validate import as_float, as_int
from optarm.collision import CollisionModel
from optarm.errors import InputError
from optarm.ik.limits import resolve_limits
from optarm.ik.restarts import RESTARTS
from optarm.ik.tasks import Posture

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["IKOptions", "ConstrainedOptions", "OPTION_RULES"]


def _boolean(robot: Robot, name: str, value: Any, where: str) -> dict[str, Any]:
    if not isinstance(value, (bool, np.bool_)):
        raise InputError(f"The '{name}' option of {where} must be True or False. Got {value!r}.")
    return {name: bool(value)}


def _float_rule(minimum: float, strict: bool, below_one: bool = False):
    def rule(robot: Robot, name: str, value: Any, where: str) -> dict[str, Any]:
        number = as_float(name, value, where, minimum=minimum, strict=strict)
        if below_one and number >= 1:
            raise InputError(f"The '{name}' option of {where} must be a float in (0, 1). "
                             f"Got {value!r}.")
        return {name: number}
    return rule


def _integer_rule(maximum: int):
    def rule(robot: Robot, name: str, value: Any, where: str) -> dict[str, Any]:
        return {name: as_int(name, value, where, minimum=0, maximum=maximum)}
    return rule


C_INT_MAX = 2**31 - 1
"""The largest iteration or restart count (a C int in the compiled solvers)."""


def _solver(robot: Robot, name: str, value: Any, where: str) -> dict[str, Any]:
    if not isinstance(value, str):
        raise InputError(f"The 'solver' option of {where} must be a string. Got {value!r}.")
    return {name: value}


def posture_task(value: Any, where: str) -> Posture:
    """The `posture` keyword of `ik.solve`: an `ik.Posture`, appended to the tasks."""
    if not isinstance(value, Posture):
        raise InputError(f"The 'posture' option of {where} must be an ik.Posture or None. "
                         f"Got {value!r}.")
    return value


def _collision(robot: Robot, name: str, value: Any, where: str) -> dict[str, Any]:
    if not isinstance(value, CollisionModel):
        raise InputError(f"The 'collision' option of {where} must be an "
                         f"optarm.collision.CollisionModel or None. Got {value!r}.")
    if value.robot is not robot and (value.robot.name, value.robot.nq) != (robot.name,
                                                                           robot.nq):
        raise InputError(f"The 'collision' option of {where} is a model of "
                         f"{value.robot.name!r}, not of {robot.name!r}.")
    return {name: value}


def _limits(robot: Robot, name: str, value: Any, where: str) -> dict[str, Any]:
    lower, upper = resolve_limits(robot, value, where)
    return {"lower": lower, "upper": upper}


OPTION_RULES: dict[str, Callable[[Robot, str, Any, str], dict[str, Any]]] = {
    "line_search": _boolean,
    "damping": _float_rule(0.0, strict=False),
    "error_damping": _float_rule(0.0, strict=False),
    "tol": _float_rule(0.0, strict=True),
    "error_tol": _float_rule(0.0, strict=True),
    "beta": _float_rule(0.0, strict=True, below_one=True),
    "max_iter": _integer_rule(C_INT_MAX),
    "restarts": _integer_rule(C_INT_MAX),
    "seed": _integer_rule(2**64 - 1),  # a uint64 in C
    "time_budget": _float_rule(0.0, strict=False),
    "solver": _solver,
    "limits": _limits,
    "collision": _collision,
    "min_distance": _float_rule(0.0, strict=False),
}
"""How each keyword of `ik.solve` is checked, and the option fields it sets."""

# keywords that set fields of another name
_FIELDS_OF = {"limits": ("lower", "upper")}


@functools.cache
def _keywords(cls: type) -> tuple[str, ...]:
    out: list[str] = []
    for f in dataclasses.fields(cls):
        keyword = next((k for k, fields in _FIELDS_OF.items() if f.name in fields), f.name)
        if keyword not in out:
            out.append(keyword)
    return tuple(out)


@dataclass(frozen=True, kw_only=True)
class IKOptions:
    """The options every method takes.

    Attributes:
        tol: ε > 0 of the stopping test on the (projected) gradient.
        max_iter: maximum number of iterations (of one attempt).
        error_tol: task-error norm below which a stationary point counts as converged.

    ``posture`` is a keyword of every method too: `ik.solve` appends it to the tasks
    (`posture_task`).
    """

    tol: float = 1e-6
    max_iter: int = 200
    error_tol: float = 1e-4

    method: ClassVar[str] = ""

    @classmethod
    def keywords(cls) -> list[str]:
        """The keywords of `ik.solve` these options take (and "posture", a task)."""
        return [*_keywords(cls), "posture"]

    @classmethod
    def defaults(cls, robot: Robot) -> dict[str, Any]:
        """Values of the fields without a plain default, for this robot."""
        return {}

    @classmethod
    def from_keywords(cls, robot: Robot, where: str, **given: Any):
        """Validate the keywords a caller gave (None values are omitted) into options.

        Options of scalar keywords are validated once per robot and reused (their arrays are
        read-only).

        Raises:
            InputError: a keyword the method does not take, or a bad value (named).
        """
        if all(isinstance(v, (bool, int, float, str)) for v in given.values()):
            key = (cls, where, tuple(sorted(given.items())))
            return robot.build_cache.get(IKOptions.from_keywords, key,
                                         lambda: cls._validate(robot, where, given))
        return cls._validate(robot, where, given)

    @classmethod
    def _validate(cls, robot: Robot, where: str, given: dict[str, Any]):
        accepted = _keywords(cls)
        extra = [k for k in given if k not in accepted]
        if extra:
            raise InputError(f"The option(s) {extra} of {where} do not apply to method "
                             f"'{cls.method}' (it takes {', '.join(accepted)}).")
        values = cls.defaults(robot)
        for name, value in given.items():
            values.update(OPTION_RULES[name](robot, name, value, where))
        for value in values.values():
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
        return cls(**values)


@dataclass(frozen=True, kw_only=True)
class ConstrainedOptions(IKOptions):
    """The options of the methods that keep q within joint limits ("nlp", "qp").

    Attributes:
        lower, upper: (nq,) joint limits every returned q satisfies (default the robot's).
        solver: the backend (None: the method's default).
        restarts: restarts from seeded random guesses within the limits when a solve fails.
        time_budget: stop restarting after this many seconds (None: no limit).
        seed: seed of the restart guesses.
        collision: a `CollisionModel` whose distances every converged q keeps >= min_distance
            (None: no collision avoidance); min_distance: that clearance [m].
    """

    lower: np.ndarray
    upper: np.ndarray
    solver: str | None = None
    restarts: int = RESTARTS
    time_budget: float | None = None
    seed: int = 0
    collision: CollisionModel | None = None
    min_distance: float = 0.0

    @classmethod
    def defaults(cls, robot: Robot) -> dict[str, Any]:
        """The robot's limits."""
        lower, upper = resolve_limits(robot, None, "")
        return {**super().defaults(robot), "lower": lower, "upper": upper}
