"""The table of exportable functions: what `codegen` can turn into C, by name.

The table lives here, low, so that the modules that own an exportable function register it
(the `Robot`'s model functions, the IK steps, the simulation step) and `codegen` looks it up,
without `codegen` importing them: layers point down.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import casadi as ca

from optarm.errors import InputError

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["ExportTable", "EXPORTABLE", "register_exportable", "GeneratedSource", "SourceExport",
           "SOURCE_EXPORTS", "register_source_export", "ProblemExport", "PROBLEM_EXPORTS",
           "register_problem_export", "problem_export", "functions_readme", "renamed"]

Builder = Callable[["Robot"], ca.Function]


class ExportTable(Mapping[str, Builder]):
    """Exportable function names, in registration order, each with its builder ``f(robot)``."""

    def __init__(self) -> None:
        self._builders: dict[str, Builder] = {}

    def __getitem__(self, name: str) -> Builder:
        return self._builders[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._builders)

    def __len__(self) -> int:
        return len(self._builders)

    def __repr__(self) -> str:
        return f"ExportTable({list(self._builders)})"

    def register(self, name: str, builder: Builder) -> None:
        """Add `name`; a second registration of the same name must be the same builder."""
        if self._builders.get(name, builder) is not builder:
            raise ValueError(f"the exportable function '{name}' is already registered")
        self._builders[name] = builder

    def build(self, robot: Robot, name: str) -> ca.Function:
        """The robot's function `name`.

        Raises:
            InputError: `name` is not exportable (the message lists the exportable ones).
        """
        if name not in self._builders:
            raise InputError(f"Cannot export '{name}'. Exportable functions: "
                             f"{', '.join(self._builders)} (each also as <name>_batch).")
        return self._builders[name](robot)


EXPORTABLE = ExportTable()
"""The one table of exportable functions."""


def register_exportable(name: str, builder: Builder) -> None:
    """Register `builder(robot) -> casadi.Function` as the exportable function `name`.

    Args:
        name: the exportable name (a C identifier).
        builder: ``builder(robot)``, returning the robot's CasADi function.
    """
    EXPORTABLE.register(name, builder)


@dataclass(frozen=True)
class GeneratedSource:
    """C code around CasADi kernels: what a source export adds to a generated file.

    Attributes:
        functions: the CasADi kernels its code calls (generated like any function).
        source: C code appended after the kernels in the .c file.
        header: declarations added to the .h file.
        readme: a Markdown section for the generated README.
    """

    functions: list[ca.Function]
    source: str
    header: str
    readme: str


@dataclass(frozen=True)
class SourceExport:
    """An exportable that is more than one CasADi function (e.g. a whole IK solver in C).

    Members of one `group` are generated together, so that code they share is written once.

    Attributes:
        group: the group ("ik").
        member: this export within it ("pose").
        generate: ``generate(robot, prefix, members, collision) -> GeneratedSource`` for the
            group's members asked for (`collision`: a collision model, or None).
        bind: ``bind(robot, library, prefix, member, collision) -> callable``: the export as a
            Python callable on a compiled library (`codegen.CompiledLibrary`).
    """

    group: str
    member: str
    generate: Callable[[Robot, str, list[str], Any], GeneratedSource]
    bind: Callable[[Robot, Path, str, str, Any], Callable[..., Any]]


SOURCE_EXPORTS: dict[str, SourceExport] = {}
"""Source exports by name ("ik_pose", ...)."""


def register_source_export(name: str, export: SourceExport) -> None:
    """Register a source export under `name`.

    Args:
        name: the exportable name (``ik_pose``, ...).
        export: the `SourceExport`.

    Raises:
        ValueError: another export is already registered under `name`.
    """
    if SOURCE_EXPORTS.get(name, export) is not export:
        raise ValueError(f"the source export '{name}' is already registered")
    SOURCE_EXPORTS[name] = export


@dataclass(frozen=True)
class ProblemExport:
    """How an object that describes a whole problem (e.g. an ``ik.Problem``) becomes C.

    Attributes:
        generate: ``generate(robot, problem, prefix, collision) -> GeneratedSource``.
        bind: ``bind(robot, library, prefix, problem, collision) -> callable``: the solver as
            a Python callable on a compiled library (`codegen.CompiledLibrary.solve`).
        entry: the name of its C entry point, ``<prefix>_<entry>`` (and of the callable in
            `codegen.CompiledLibrary.solvers`).
    """

    generate: Callable[[Robot, Any, str, Any], GeneratedSource]
    bind: Callable[[Robot, Path, str, Any, Any], Callable[..., Any]]
    entry: str = "solve"


PROBLEM_EXPORTS: dict[type, ProblemExport] = {}
"""Problem exports by the type of the object they export."""


def register_problem_export(kind: type, export: ProblemExport) -> None:
    """Register how objects of type `kind` are exported as a whole solver.

    Args:
        kind: the type of the problem objects (e.g. ``ik.Problem``).
        export: the `ProblemExport`.
    """
    PROBLEM_EXPORTS[kind] = export


def problem_export(value: object) -> ProblemExport | None:
    """The `ProblemExport` of an object (None when it is not a registered problem).

    Args:
        value: any object (e.g. the `functions` argument of `codegen.generate`).

    Returns:
        The export of the first registered type `value` is an instance of, or None.
    """
    for kind, export in PROBLEM_EXPORTS.items():
        if isinstance(value, kind):
            return export
    return None


def functions_readme(robot: str, joints: list[str], prefix: str, functions: list[ca.Function],
                     sections: list[str]) -> str:
    """The README of generated C: the exported functions' table, then `sections`.

    Args:
        robot: the robot's name.
        joints: the joint names, in order.
        prefix: the C prefix.
        functions: the exported CasADi functions (the table's rows; none: no table).
        sections: more Markdown, appended in order.

    Returns:
        The README's Markdown text.
    """
    parts = [f"""# {prefix}: C code of the {robot} model, generated by optarm

`{prefix}.c` and `{prefix}.h` need no CasADi and no other library than libm; they build with
`cc -std=c99 -O2 -Wall -Wextra -Werror -c {prefix}.c`. Joint order:
{", ".join(joints)}.
"""]
    if functions:
        rows = []
        for f in functions:
            ins = ", ".join(f"{f.name_in(i)} ({f.size1_in(i)}×{f.size2_in(i)})"
                            for i in range(f.n_in()))
            outs = ", ".join(f"{f.name_out(i)} ({f.size1_out(i)}×{f.size2_out(i)})"
                             for i in range(f.n_out()))
            rows.append(f"| `{f.name()}` | {ins} | {outs} |")
        first = functions[0].name()
        parts.append(f"""
## Functions

| function | inputs | outputs |
|---|---|---|
{chr(10).join(rows)}

Matrices are stored column by column (column-major), dense. Calling one function (CasADi's
standard C API):

```c
#include <stdlib.h>
#include "{prefix}.h"

casadi_int sz_arg, sz_res, sz_iw, sz_w;
{first}_work(&sz_arg, &sz_res, &sz_iw, &sz_w);   /* sizes of the work arrays */
const casadi_real **arg = malloc(sz_arg * sizeof *arg);
casadi_real **res = malloc(sz_res * sizeof *res);
casadi_int *iw = malloc((sz_iw + 1) * sizeof *iw);
casadi_real *w = malloc((sz_w + 1) * sizeof *w);
arg[0] = q;        /* inputs in the order of the table */
res[0] = out;      /* outputs likewise */
int status = {first}(arg, res, iw, w, 0);        /* 0 on success */
```

(`{first}_SZ_ARG`, `_SZ_RES`, `_SZ_IW`, `_SZ_W` give the same sizes at compile time.)
A `_batch` function takes its inputs side by side (column k is call k) and returns its outputs
the same way.
""")
    parts += sections
    parts.append("\nSee optarm's `examples/c/` for complete programs.\n")
    return "".join(parts)


def renamed(f: ca.Function, name: str) -> ca.Function:
    """`f` under another name (what its generated C symbol will be), same inputs and outputs.

    Args:
        f: the CasADi function.
        name: the new name.

    Returns:
        A CasADi function `name` that calls `f`.
    """
    inputs = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    return ca.Function(name, inputs, f.call(inputs), f.name_in(), f.name_out())
