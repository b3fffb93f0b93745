"""The options of the IK methods: one frozen object per method, each option declared once.

Every option is one dataclass field whose metadata holds its rule and its documentation
(`option`); a method's own default of an inherited option is one `override`. Everything else
is generated from these declarations:

- the validation of the keywords of `ik.solve` (`IKOptions.from_keywords`: one rule per field,
  an option the method does not take refused by name);
- the options classes' "Attributes" documentation and `ik.solve`'s table of defaults;
- the C options struct ``<prefix>_ik_options`` of the compiled solvers (`IK_OPTIONS`): its
  declaration, its ctypes mirror, ``<prefix>_ik_default_options`` ("qp"'s defaults) and the C
  check of its values.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from optarm.collision import CollisionModel
from optarm.compile import tables
from optarm.compile.tables import (
    BUDGET,
    COUNT,
    FINITE,
    FLAG,
    FRACTION,
    NON_NEGATIVE,
    POSITIVE,
    SEED,
    Check,
    Member,
    Struct,
)
from optarm.errors import InputError
from optarm.ik.limits import resolve_limits
from optarm.ik.tasks import Posture

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["IKOptions", "ConstrainedOptions", "GaussNewtonOptions", "QPOptions", "NLPOptions",
           "option", "override", "rules", "posture_task", "IK_OPTIONS", "IK_INFO", "c_options",
           "RESTARTS",
           "QP_MAX_ITER", "QP_RESTARTS", "BOX"]

RESTARTS = 5
"""Default number of restarts from random guesses when a constrained solve fails."""
QP_MAX_ITER = 20
"""Default iterations of one "qp" attempt: a solve that needs more is better restarted."""
QP_RESTARTS = 20
"""Default restarts of "qp" (each cheap; `time_budget` bounds them in time)."""
BOX = "box"
"""optarm's own QP solvers ("qp"'s default): with a C compiler the whole solve runs in C."""

Validator = Callable[["Robot", str, Any, str], dict[str, Any]]


def option(default: Any = dataclasses.MISSING, *, check: tables.Check | Validator, doc: str,
           c: str | None = None) -> Any:
    """A declared option: its default, its rule (a check or a validator), its documentation.

    Args:
        default: the default (MISSING: given per robot by the class's `defaults`).
        check: a `optarm.compile.tables.Check`, or ``validate(robot, keyword, value, where)
            -> {field: value}`` for what needs more (limits, a collision model).
        doc: what it is.
        c: its member in the C options struct, when it has one (the option's name if "").
    """
    return field(default=default, metadata={"check": check, "doc": doc, "c": c})


def override(default: Any) -> Any:
    """A method's own default of an inherited option (its rule and doc are the option's)."""
    return field(default=default, metadata={"override": True})


@functools.cache
def rules(cls: type) -> dict[str, dict[str, Any]]:
    """Each field of an options class: its metadata ("check", "doc", "c"), looked up the MRO."""
    out: dict[str, dict[str, Any]] = {}
    for f in dataclasses.fields(cls):
        for klass in cls.__mro__:
            own = klass.__dict__.get("__dataclass_fields__", {}).get(f.name)
            if own is not None and "check" in own.metadata:
                out[f.name] = dict(own.metadata)
                break
    return out


def _solver(robot: Robot, name: str, value: Any, where: str) -> dict[str, Any]:
    if not isinstance(value, str):
        raise InputError(f"The 'solver' option of {where} must be a string. Got {value!r}.")
    return {name: value}


def _collision(robot: Robot, name: str, value: Any, where: str) -> dict[str, Any]:
    if not isinstance(value, CollisionModel):
        raise InputError(f"The 'collision' option of {where} must be an "
                         f"optarm.collision.CollisionModel or None. Got {value!r}.")
    if value.robot is not robot and (value.robot.name, value.robot.nq) != (robot.name,
                                                                           robot.nq):
        raise InputError(f"The 'collision' option of {where} is a model of "
                         f"{value.robot.name!r}, not of {robot.name!r}.")
    return {name: value}


SEEDS = ("random", "analytic")
"""The values of the `seeds` option (`optarm.ik.seeding`)."""


def _seeds(robot: Robot, name: str, value: Any, where: str) -> dict[str, Any]:
    if not isinstance(value, str) or value not in SEEDS:
        raise InputError(f"The 'seeds' option of {where} must be one of {list(SEEDS)}. "
                         f"Got {value!r}.")
    return {name: value}


def posture_task(value: Any, where: str) -> Posture:
    """The `posture` keyword of `ik.solve`: an `ik.Posture`, appended to the tasks."""
    if not isinstance(value, Posture):
        raise InputError(f"The 'posture' option of {where} must be an ik.Posture or None. "
                         f"Got {value!r}.")
    return value


def _limits(robot: Robot, name: str, value: Any, where: str) -> dict[str, Any]:
    lower, upper = resolve_limits(robot, value, where)
    return {"lower": lower, "upper": upper}


def _documented(cls: type) -> type:
    """Append the fields' documentation and defaults to the class docstring."""
    lines = ["", "", "    Its options (their defaults):", ""]
    for name, meta in rules(cls).items():
        f = cls.__dataclass_fields__[name]
        default = "" if f.default is dataclasses.MISSING else f" (default ``{f.default!r}``)"
        lines.append(f"    - ``{name}``: {meta['doc']}{default}.")
    cls.__doc__ = (cls.__doc__ or "").rstrip() + "\n".join(lines) + "\n"
    return cls


@_documented
@dataclass(frozen=True, kw_only=True)
class IKOptions:
    """The options every method takes.

    ``posture`` is a keyword of every method too: `ik.solve` appends it to the tasks.
    """

    tol: float = option(1e-6, check=POSITIVE, c="tolerance",
                        doc="ε > 0 of the stopping test on the (projected) gradient")
    max_iter: int = option(200, check=COUNT, c="max_iter",
                           doc="maximum number of iterations (of one attempt)")
    error_tol: float = option(1e-4, check=POSITIVE, c="error_tolerance",
                              doc="task-error norm below which a stationary point counts as "
                                  "converged")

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
            key = (cls, where, tuple(sorted(given.items())),
                   tuple(type(v) for _, v in sorted(given.items())))   # (True is not 1)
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
        fields = rules(cls)
        for keyword, value in given.items():
            name = _FIELD_OF.get(keyword, keyword)
            check = fields[name]["check"]
            if isinstance(check, Check):
                values[name] = check.python(keyword, value, where)
            else:
                values.update(check(robot, keyword, value, where))
        for value in values.values():
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
        return cls(**values)


_FIELD_OF = {"limits": "lower"}
"""Keywords that set fields of other names (limits: lower and upper)."""


@functools.cache
def _keywords(cls: type) -> tuple[str, ...]:
    names = {v: k for k, v in _FIELD_OF.items()}
    out: list[str] = []
    for f in dataclasses.fields(cls):
        if f.name == "upper":
            continue
        keyword = names.get(f.name, f.name)
        if keyword not in out:
            out.append(keyword)
    return tuple(out)


@dataclass(frozen=True, kw_only=True)
class GaussNewtonModel:
    """The options of the Gauss-Newton model of the cost ("gauss-newton", "qp")."""

    line_search: bool = option(False, check=FLAG, c="line_search",
                               doc="backtracking line search on ½‖ē‖² along each step")
    damping: float = option(1e-8, check=NON_NEGATIVE, c="damping",
                            doc="λ >= 0 added to the Gauss-Newton Hessian")
    beta: float = option(0.5, check=FRACTION, c="beta",
                         doc="line-search reduction factor in (0, 1)")


@_documented
@dataclass(frozen=True, kw_only=True)
class ConstrainedOptions(IKOptions):
    """The options of the methods that keep q within joint limits ("nlp", "qp")."""

    lower: np.ndarray | None = option(None, check=_limits, c="lower",
                                      doc="(nq,) joint limits every returned q satisfies "
                                          "(keyword `limits`: (lower, upper); None: the "
                                          "robot's)")
    upper: np.ndarray | None = option(None, check=_limits, c="upper",
                                      doc="(nq,) the upper limits (None: the robot's)")
    solver: str | None = option(None, check=_solver, doc="the backend (None: the method's)")
    restarts: int = option(RESTARTS, check=COUNT, c="restarts",
                           doc="restarts from seeded random guesses within the limits when a "
                               "solve fails")
    time_budget: float = option(math.inf, check=BUDGET, c="time_budget",
                                doc="stop restarting after this many seconds (inf: no limit)")
    seed: int = option(0, check=SEED, c="seed", doc="seed of the restart guesses")
    seeds: str = option("random", check=_seeds,
                        doc="the guesses: 'random' (restarts from seeded random guesses) or "
                            "'analytic' (first every closed-form branch of the first goal "
                            "Pose, nearest q_init first, each polished once; then random: "
                            "`optarm.ik.seeding`)")
    collision: CollisionModel | None = option(
        None, check=_collision, doc="a `CollisionModel` whose distances every converged q keeps "
                                    ">= min_distance (None: no collision avoidance)")
    min_distance: float = option(0.0, check=NON_NEGATIVE, doc="that clearance [m]")

    @classmethod
    def defaults(cls, robot: Robot) -> dict[str, Any]:
        """The robot's limits."""
        lower, upper = resolve_limits(robot, None, "")
        return {**super().defaults(robot), "lower": lower, "upper": upper}


@_documented
@dataclass(frozen=True, kw_only=True)
class GaussNewtonOptions(GaussNewtonModel, IKOptions):
    """Options of "gauss-newton"."""

    method = "gauss-newton"


@_documented
@dataclass(frozen=True, kw_only=True)
class QPOptions(GaussNewtonModel, ConstrainedOptions):
    """Options of "qp": those of every constrained method, and the Gauss-Newton model's.

    Its defaults (tuned on the TRAC-IK protocol, see the README) differ from the other
    methods': `QP_MAX_ITER` iterations per attempt and `QP_RESTARTS` restarts.
    """

    max_iter: int = override(QP_MAX_ITER)
    restarts: int = override(QP_RESTARTS)
    error_damping: float = option(0.01, check=NON_NEGATIVE, c="error_damping",
                                  doc="μ >= 0: μ‖ē‖² more damping, large far from a solution "
                                      "and vanishing at one (Sugihara's Levenberg-Marquardt "
                                      "rule); fewer iterations from far guesses")

    method = "qp"

    @classmethod
    def like(cls, options: ConstrainedOptions) -> QPOptions:
        """These options with another constrained method's common fields (the box solver)."""
        common = {f.name: getattr(options, f.name) for f in dataclasses.fields(
            ConstrainedOptions)}
        return cls(**{**common, "solver": None})


@_documented
@dataclass(frozen=True, kw_only=True)
class NLPOptions(ConstrainedOptions):
    """Options of "nlp": those of every constrained method; `solver` an nlpsol plugin."""

    method = "nlp"


def _member(name: str, c_type: str, size: str | None = None) -> Member:
    """The C member of the option `name` (its rule, documentation and "qp"'s default)."""
    meta = rules(QPOptions)[name]
    default = QPOptions.__dataclass_fields__[name].default
    check = meta["check"] if isinstance(meta["check"], Check) else FINITE
    return Member(meta["c"], c_type, meta["doc"], size,
                  None if default is dataclasses.MISSING or default is None else float(default),
                  check if size is None else Check("float", infinite=True), name)


IK_OPTIONS = Struct((
    _member("tol", "double"), _member("error_tol", "double"), _member("max_iter", "int"),
    _member("restarts", "int"), _member("time_budget", "double"), _member("seed", "uint64_t"),
    _member("line_search", "int"), _member("damping", "double"),
    _member("error_damping", "double"), _member("beta", "double"),
    Member("weight", "double", "posture weight w >= 0 on the joints a problem moves (0: none)",
           default=0.0, check=NON_NEGATIVE),
    Member("q_posture", "double", "postural configuration (of every joint; the moved ones "
           "count)", "nq", 0.0, FINITE),
    _member("lower", "double", "nq"), _member("upper", "double", "nq")),
    extra_checks=("for (j = 0; j < @NQ@; ++j) if (!(o->lower[j] <= o->upper[j]) "
                  "|| o->lower[j] == HUGE_VAL || o->upper[j] == -HUGE_VAL) return -1;",))
"""``<prefix>_ik_options``, generated from the options above ("qp"'s defaults); weight and
q_posture are the C API's own (in Python, a posture is a task)."""

IK_INFO = Struct((
    Member("iterations", "int", "iterations over all attempts"),
    Member("restarts", "int", "restarts used"),
    Member("error", "double", "task-error norm at q_out"),
    Member("solve_time", "double", "wall time [s] (monotonic clock)"),
    Member("clipped", "int", "joints of q_init outside the limits, clipped into them (0: none)")))
"""``<prefix>_ik_info``: what a solve did."""


def c_options(options: IKOptions, **given: Any) -> dict[str, float]:
    """The C options' values of validated options (`IK_OPTIONS` members by name).

    Members the options do not have take their default; `given` (C member names) override.
    """
    out = {}
    for m in IK_OPTIONS.members:
        value = getattr(options, m.python, None) if m.python else None
        if value is None:
            value = m.default
        out[m.name] = value
    out.update(given)
    return out
