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
           "SOURCE_EXPORTS", "register_source_export", "renamed"]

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
    """Register `builder(robot) -> casadi.Function` as the exportable function `name`."""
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
    """Register a source export under `name`."""
    if SOURCE_EXPORTS.get(name, export) is not export:
        raise ValueError(f"the source export '{name}' is already registered")
    SOURCE_EXPORTS[name] = export


def renamed(f: ca.Function, name: str) -> ca.Function:
    """`f` under another name (what its generated C symbol will be), same inputs and outputs."""
    inputs = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    return ca.Function(name, inputs, f.call(inputs), f.name_in(), f.name_out())
