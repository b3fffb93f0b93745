"""C code generation of a robot's functions, and compiled libraries of them.

`generate` writes C sources that compile on their own (CasADi's standard C API, no CasADi
needed); `compile` builds and loads a shared library whose methods match `Robot`'s. What can
be exported is the table `EXPORTABLE` (`optarm.compile.exports`): the model functions and the
solvers their modules register; codegen looks names up there and imports no solver.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from optarm._validate import as_array, as_int, output_directory
from optarm.collision import CollisionModel
from optarm.compile import (
    EXPORTABLE,
    FLAGS,
    SOURCE_EXPORTS,
    Evaluator,
    GeneratedSource,
    c_name,
    cache_dir,
    cache_key,
    check_identifier,
    compiler,
    functions_readme,
    problem_export,
    renamed,
    stored_library,
    write_c,
)
from optarm.errors import InputError
from optarm.robot import as_robot
from optarm.symbolic import GRAVITY

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["generate", "compile", "CompiledLibrary", "GeneratedCode", "EXPORTABLE",
           "SOURCE_EXPORTS", "exportable_names", "ExportPlan", "export_plan",
           "c_prefix"]


def exportable_names() -> list[str]:
    """Every name `generate` accepts: the functions, then the whole solvers (``ik_pose``, ...).

    Returns:
        The names of `EXPORTABLE`, then those of the source exports (without ``_batch``).
    """
    return [*EXPORTABLE, *SOURCE_EXPORTS]


def _checked_collision(robot: Robot, collision) -> CollisionModel | None:
    if collision is None:
        return None
    if not isinstance(collision, CollisionModel) or collision.robot.nq != robot.nq:
        raise InputError(f"The 'collision' argument of optarm.codegen must be a "
                         f"CollisionModel of {robot.name!r}. Got {collision!r}.")
    if not collision.pairs:
        raise InputError("The collision model given to optarm.codegen checks no pair.")
    return collision


@dataclass(frozen=True)
class ExportPlan:
    """What to generate for a list of names.

    The CasADi functions (the solvers' kernels included), the C sources of the whole solvers,
    the entry points' names (`symbols`) and the solvers asked for.
    """

    functions: list[ca.Function]
    sources: list[GeneratedSource]
    symbols: list[str]
    solvers: list[str]
    problem: object = None


def export_plan(robot: Robot, names: Sequence[str] | object, prefix: str, batch: int,
                collision: CollisionModel | None = None) -> ExportPlan:
    """Resolve exportable `names` (functions, ``<name>_batch``, whole solvers) for `prefix`.

    `names` may also be a whole problem (an ``ik.Problem``): then the plan is its solver,
    ``<prefix>_solve`` on ``<prefix>_params``. With a collision model, the whole IK solvers
    also solve clear of its collisions (the obstacles an input).

    Args:
        robot: the `optarm.Robot`.
        names: one name or a list of names of `exportable_names` (functions also as
            ``<name>_batch``), or an ``ik.Problem``.
        prefix: the C prefix of every symbol (a C identifier).
        batch: number of calls of the batched variants (>= 1).
        collision: a `CollisionModel` for the whole IK solvers (None: none).

    Returns:
        An `ExportPlan`: the CasADi functions to generate, the C sources of the whole solvers,
        the entry points' symbols and the solvers asked for (and the problem, for one).

    Raises:
        InputError: a name that is not a C identifier or not exportable, or no name at all.
    """
    check_identifier("prefix", prefix, True)
    batch = as_int("batch", batch, "optarm.codegen", minimum=1)
    export = problem_export(names)
    if export is not None:
        source = export.generate(robot, names, prefix, collision)
        return ExportPlan(source.functions, [source], [f"{prefix}_{export.entry}"], [], names)
    if isinstance(names, str):
        names = [names]
    if not names:
        raise InputError("Name at least one function to export.")
    functions, symbols, groups = [], [], {}
    for name in names:
        check_identifier("function name", name)
        if name in SOURCE_EXPORTS:
            export = SOURCE_EXPORTS[name]
            groups.setdefault(export.group, (export, []))[1].append(export.member)
            symbols.append(f"{prefix}_{name}")
            continue
        base_name = name.removesuffix("_batch")
        if base_name not in EXPORTABLE:
            raise InputError(f"Cannot export '{name}'. Exportable functions: "
                             f"{', '.join(exportable_names())} (functions also as <name>_batch).")
        f = renamed(EXPORTABLE.build(robot, base_name), f"{prefix}_{base_name}")
        if name.endswith("_batch"):
            f = f.map(f"{prefix}_{name}", "serial", batch, [], [], {})
        functions.append(f)
        symbols.append(f.name())
    sources = [export.generate(robot, prefix, members, collision)
               for export, members in groups.values()]
    seen = {f.name() for f in functions}
    for source in sources:
        for f in source.functions:
            if f.name() not in seen:
                functions.append(f)
                seen.add(f.name())
    solvers = [n for n in names if n in SOURCE_EXPORTS]
    return ExportPlan(functions, sources, symbols, solvers)


@dataclass(frozen=True)
class GeneratedCode:
    """What `generate` wrote."""

    source: Path
    header: Path
    readme: Path
    symbols: list[str]


def generate(robot: Robot, functions: Sequence[str] | object = ("rnea",),
             directory: str | os.PathLike = "out",
             prefix: str | None = None, batch: int = 1000,
             collision: CollisionModel | None = None) -> GeneratedCode:
    """Write C code of the robot's functions: ``<prefix>.c``, ``<prefix>.h`` and a README.

    The code is CasADi's standard C API (``<prefix>_<function>``, ``..._work``,
    ``..._incref``, ...) and compiles on its own (``cc -O3 -c <prefix>.c``), without CasADi.

    Args:
        robot: the `optarm.Robot`.
        functions: names of `EXPORTABLE`; ``<name>_batch`` maps the function over `batch`
            inputs stored side by side (column k of each input is call k); or an
            ``ik.Problem``: its whole solver, ``<prefix>_solve(&params, ...)`` with a
            parameter struct of one named field per target, weight and tolerance.
        directory: where to write (created).
        prefix: C prefix; default the robot's name. Must be a C identifier.
        batch: number of calls of the batched variants.
        collision: a `CollisionModel`: the whole IK solvers (``ik_pose``, ...) also solve clear
            of its collisions, its obstacles' parameters an input of the C function.

    Returns:
        A `GeneratedCode`: the paths of the .c, .h and README files written and the exported
        C symbols.

    Raises:
        InputError: a prefix or function name that is not a C identifier or not exportable
            (before any file is written).
    """
    robot = as_robot(robot, "codegen.generate")
    prefix = c_prefix(robot, prefix)
    plan = export_plan(robot, functions, prefix, batch, _checked_collision(robot, collision))
    marks = {f"{prefix}.c": "automatically generated by CasADi",
             f"{prefix}.h": "automatically generated by CasADi", "README.md": "generated by optarm"}
    directory = output_directory(directory, "optarm.codegen", marks)
    try:
        source, header = write_c(plan.functions, prefix, directory,
                                 "".join(s.source for s in plan.sources),
                                 "".join(s.header for s in plan.sources))
        readme = directory / "README.md"
        readme.write_text(functions_readme(robot.name, robot.joint_names, prefix, [
            f for f in plan.functions if f.name() in plan.symbols],
            [s.readme for s in plan.sources]))
    except (OSError, RuntimeError) as error:   # (CasADi's code generator raises RuntimeError)
        reason = getattr(error, "strerror", None) or str(error).strip().splitlines()[-1]
        reason = reason.rstrip(".")
        raise InputError(f"optarm.codegen cannot write its files into {directory}: "
                         f"{reason}.") from None
    return GeneratedCode(source, header, readme, plan.symbols)


def c_prefix(robot: Robot, prefix: str | None) -> str:
    """The C prefix: the given one (checked), else the robot's name made an identifier.

    Args:
        robot: the `optarm.Robot` (its name).
        prefix: the C prefix asked for, or None.

    Returns:
        `prefix`, or `c_name` of the robot's name.

    Raises:
        InputError: a prefix that is not a C identifier, or too long to name files.
    """
    return c_name(robot.name) if prefix is None else check_identifier("prefix", prefix, True)


class CompiledLibrary:
    """A shared library of the robot's functions, loaded with `casadi.external`.

    Methods mirror `Robot`'s numeric ones (``lib.fk(q)``, ``lib.rnea(q, qd, qdd)``, ...) for
    the functions it was built with; `call(name, *args)` calls any of them, batched ones too.
    The whole IK solvers it was built with are ``lib.ik_pose(T, q_init, **options)`` (also
    `ik_position`, `ik_position_roll`; the options of ``ik.solve(method="qp")``), `ik_all`.

    Attributes:
        path: the shared library.
        functions: {name: casadi.Function} of the loaded functions (names without prefix).
        solvers: {name: callable} of the whole solvers it holds.
        reused: True when an existing library from the cache was loaded.
    """

    def __init__(self, robot: Robot, path: Path, prefix: str, names: list[str], reused: bool,
                 solvers: Sequence[str] = (), collision: CollisionModel | None = None,
                 problem: object = None):
        self.robot = robot
        self.path = path
        self.prefix = prefix
        self.reused = reused
        self.functions = {name: ca.external(f"{prefix}_{name}", str(path)) for name in names}
        self._evaluators = {name: Evaluator(f) for name, f in self.functions.items()}
        self.solvers = {name: SOURCE_EXPORTS[name].bind(robot, path, prefix,
                                                        SOURCE_EXPORTS[name].member, collision)
                        for name in solvers}
        if problem is not None:
            export = problem_export(problem)
            self.solvers[export.entry] = export.bind(robot, path, prefix, problem, collision)

    def __repr__(self) -> str:
        return f"CompiledLibrary({str(self.path)!r}, functions={list(self.functions)})"

    def call(self, name: str, *args):
        """Evaluate function `name` on NumPy arrays (validated against its input sizes)."""
        if name not in self._evaluators:
            raise InputError(f"This library has no function '{name}'. It has: "
                             f"{', '.join(self._evaluators)}.")
        ev = self._evaluators[name]
        where = f"CompiledLibrary.{name}"
        if len(args) != len(ev.inputs):
            raise InputError(f"{where} takes {len(ev.inputs)} inputs "
                             f"({', '.join(ev.function.name_in())}). Got {len(args)}.")
        checked = []
        for i, value in enumerate(args):
            array = as_array(ev.function.name_in(i), value, where)
            shape = ev.inputs[i].shape
            # a vector input also takes a column or a row of its length, nothing else
            ok = array.shape == shape or (len(shape) == 1 and array.shape in
                                          ((shape[0], 1), (1, shape[0])))
            if not ok:
                raise InputError(f"The '{ev.function.name_in(i)}' argument of {where} must have "
                                 f"shape {shape}. Got shape {array.shape}.")
            checked.append(array.reshape(shape))
        return ev(*checked)

    def _solver(self, name: str):
        if name not in self.solvers:
            raise InputError(f"This library has no solver '{name}'. It has: "
                             f"{', '.join(self.solvers) or 'none'}.")
        return self.solvers[name]

    def solve(self, q_init, tasks=None, constraints=None, **options):
        """A compiled problem's solve: `ik.solve(robot, tasks, q_init, method="qp", ...)`.

        `tasks` and `constraints` (default: the problem's own) must have its structure; the
        options are those of ``ik.solve(method="qp")``.
        """
        return self._solver("solve")(q_init, tasks, constraints, **options)

    def step(self, q, qd_prev=None):
        """A compiled `ik.VelocityController`'s tick: (qd, `ik.TickInfo`), as its `step`."""
        return self._solver("step")(q, qd_prev)

    def ik_pose(self, T_world_ee, q_init, **options):
        """`ik.solve(robot, ik.Pose(T_world_ee), q_init, method="qp", **options)` in C."""
        return self._solver("ik_pose")(T_world_ee, q_init, **options)

    def ik_all(self, T_world_ee, free=None, samples: int = 8):
        """`ik.all_solutions(robot, T_world_ee, free=free)` by ``<prefix>_ik_all``."""
        return self._solver("ik_all")(T_world_ee, free, samples)

    def ik_position(self, p, q_init, **options):
        """`ik.solve(robot, ik.Position(p), q_init, method="qp", **options)` in C."""
        return self._solver("ik_position")(p, q_init, **options)

    def ik_position_roll(self, p_and_roll, q_init, **options):
        """`ik.solve(robot, ik.PositionRoll(p_and_roll), q_init, method="qp", **options)`."""
        return self._solver("ik_position_roll")(p_and_roll, q_init, **options)

    def fk(self, q):
        """`Robot.fk`, by the compiled library."""
        return self.call("fk", q)

    def jacobian(self, q):
        """`Robot.jacobian`, by the compiled library."""
        return self.call("jacobian", q)

    def analytic_jacobian(self, q):
        """`Robot.analytic_jacobian`, by the compiled library."""
        return self.call("analytic_jacobian", q)

    def jdot_qdot(self, q, qd):
        """`Robot.jdot_qdot`, by the compiled library."""
        return self.call("jdot_qdot", q, qd)

    def rnea(self, q, qd, qdd, gravity=None, f_ee=None):
        """`Robot.rnea`, by the compiled library."""
        return self.call("rnea", q, qd, qdd, GRAVITY if gravity is None else gravity,
                         np.zeros(6) if f_ee is None else f_ee)

    def gravity(self, q):
        """`Robot.gravity`, by the compiled library."""
        return self.call("gravity", q)

    def mass_matrix(self, q):
        """`Robot.mass_matrix`, by the compiled library."""
        return self.call("mass_matrix", q)

    def coriolis(self, q, qd):
        """`Robot.coriolis`, by the compiled library."""
        return self.call("coriolis", q, qd)

    def forward_dynamics(self, q, qd, tau):
        """`Robot.forward_dynamics`, by the compiled library."""
        return self.call("forward_dynamics", q, qd, tau)


def compile(robot: Robot, functions: Sequence[str] | object = ("fk", "jacobian", "rnea"),
            directory: str | os.PathLike | None = None, prefix: str | None = None,
            batch: int = 1000, collision: CollisionModel | None = None) -> CompiledLibrary:
    """Generate, compile (``$CC`` or cc, `FLAGS`) and load a library of the robot's functions.

    Libraries are cached by a hash of the functions (the model they come from), the flags, the
    compiler and the CasADi version: a second call with the same inputs loads the existing
    library.

    Args:
        robot: the `optarm.Robot`.
        functions: names of `EXPORTABLE` (``<name>_batch`` for batched variants), or an
            ``ik.Problem`` (then ``lib.solve(q_init, tasks=None, ...)`` runs its C solver).
        directory: where libraries are built and cached; default `cache_dir()`.
        prefix: C prefix (a C identifier); default the robot's name.
        batch: number of calls of the batched variants.
        collision: a `CollisionModel` for the whole IK solvers (see `generate`); their Python
            calls then take ``obstacles=`` (default the model's) and ``min_distance=``.

    Returns:
        The loaded `CompiledLibrary` (its methods call the compiled functions; ``lib.solve``
        for a problem).

    Raises:
        InputError: bad names (before any file is written).
        CompilerError: no or failing compiler.
    """
    robot = as_robot(robot, "codegen.compile")
    prefix = c_prefix(robot, prefix)
    collision = _checked_collision(robot, collision)
    plan = export_plan(robot, functions, prefix, batch, collision)
    source = "".join(s.source for s in plan.sources)
    header = "".join(s.header for s in plan.sources)
    cc = compiler()
    key = cache_key(*(f.serialize() for f in plan.functions), source, header, ca.__version__,
                    cc, *FLAGS)
    folder = Path(directory) if directory is not None else cache_dir()
    if directory is not None:
        output_directory(folder, "codegen.compile", {})
    library, reused = stored_library(plan.functions, prefix, folder / f"{prefix}_{key}", source,
                                     header, label=f"codegen.compile {prefix} of {robot.name}")
    if plan.problem is not None:
        return CompiledLibrary(robot, library, prefix, [], reused, collision=collision,
                               problem=plan.problem)
    names = [s.removeprefix(prefix + "_") for s in plan.symbols if s.removeprefix(prefix + "_")
             not in plan.solvers]
    return CompiledLibrary(robot, library, prefix, names, reused, plan.solvers, collision)
