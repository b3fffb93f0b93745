"""The table of exportable functions: what `codegen` can turn into C, by name.

The table lives here, low, so that the modules that own an exportable function register it
(the `Robot`'s model functions, the IK steps, the simulation step) and `codegen` looks it up,
without `codegen` importing them: layers point down.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from typing import TYPE_CHECKING

import casadi as ca

from optarm.errors import InputError

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["ExportTable", "EXPORTABLE", "register_exportable"]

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
