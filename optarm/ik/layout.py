"""The parameter layout of an IK problem: which slice of the parameter vector is what.

One object that Python, the C driver and the exported header share: Python fills the flat
parameter vector from the tasks (`Layout.pack`), the generated C declares it as a struct with
one named field per target, weight and tolerance (`Layout.c_struct`), copies that struct into
the vector (`Layout.c_pack`) and checks it (`Layout.c_check`), all generated from this table.
"""

from __future__ import annotations

import weakref
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from optarm.compile.tables import c_literal
from optarm.errors import InputError
from optarm.ik.tasks import Binding

__all__ = ["Field", "Layout", "CHECKS", "c_literal"]

CHECKS = {
    "finite": "finite numbers",
    "pose": "a 4x4 homogeneous transform, column-major (a rotation, bottom row 0 0 0 1)",
    "rotation": "a 3x3 rotation matrix, column-major",
    "direction": "a non-zero 3-vector",
    "weight": "finite numbers >= 0",
    "tolerance": "numbers >= 0 (HUGE_VAL: the row is free)",
}
"""What the C checks of each field kind accept (`Layout.c_check`)."""


@dataclass(frozen=True)
class Field:
    """One named slice of the parameter vector.

    Attributes:
        name: a C identifier, the struct member ("left_tool_pose", "left_tool_pose_weight").
        offset, size: the slice [offset, offset + size).
        shape: the shape of the value (a target matrix is stored column-major).
        check: a key of `CHECKS`.
        item: index of the task or constraint it belongs to (tasks first).
        role: "target", "weight" or "tolerance".
        doc: what it is, for the header.
    """

    name: str
    offset: int
    size: int
    shape: tuple[int, ...]
    check: str
    item: int
    role: str
    doc: str


class Layout:
    """The fields of a problem's parameter vector, in order.

    Attributes:
        fields: the `Field` s; size: the vector's length.
    """

    def __init__(self, fields: Sequence[Field]):
        self.fields = tuple(fields)
        self.size = sum(f.size for f in self.fields)
        self._by_name = {f.name: f for f in self.fields}

    def __repr__(self) -> str:
        return f"Layout({', '.join(f'{f.name}[{f.size}]' for f in self.fields)})"

    def field(self, name: str) -> Field:
        """The field `name` (`InputError` lists the fields)."""
        if name not in self._by_name:
            raise InputError(f"The problem has no parameter '{name}'. It has: "
                             f"{', '.join(self._by_name)}.")
        return self._by_name[name]

    def get(self, vector: np.ndarray, name: str) -> np.ndarray:
        """The value of field `name` in a parameter vector (its shape)."""
        f = self.field(name)
        return vector[f.offset:f.offset + f.size].reshape(f.shape, order="F")

    def set(self, vector: np.ndarray, name: str, value: np.ndarray) -> None:
        """Write field `name` of a parameter vector (a value of its shape, or flat)."""
        f = self.field(name)
        vector[f.offset:f.offset + f.size] = np.asarray(value, dtype=float).ravel(order="F")

    def bindings(self, vector: np.ndarray, owner: weakref.ref) -> Iterator[Binding]:
        """Each item's `Binding` into `vector` (writable views of its slices), items in order.

        Args:
            vector: (size,) the parameter buffer of a program.
            owner: a weak reference to its holder.
        """
        roles: dict[int, dict[str, Field]] = {}
        for f in self.fields:
            roles.setdefault(f.item, {})[f.role] = f

        def view(f: Field) -> np.ndarray:
            return vector[f.offset:f.offset + f.size]

        for item in sorted(roles):
            fields = roles[item]
            target = fields["target"]
            weight = fields.get("weight")
            yield Binding(owner, view(target).reshape(target.shape, order="F"),
                          None if weight is None else view(weight), view(fields["tolerance"]))

    # -- C ------------------------------------------------------------------------------------

    def c_struct(self, type_name: str) -> str:
        """The C struct of the parameters: one double array per field."""
        members = "\n".join(f"  double {f.name}[{max(f.size, 1)}];  /* {f.doc} */"
                            for f in self.fields)
        return f"typedef struct {{\n{members or '  double none[1];'}\n}} {type_name};\n"

    def c_pack(self, struct: str, vector: str) -> str:
        """C statements copying struct `struct` (a pointer) into the double array `vector`."""
        return "\n".join(
            f"  memcpy({vector} + {f.offset}, {struct}->{f.name}, {f.size} * sizeof(double));"
            for f in self.fields if f.size)

    def c_defaults(self, name: str, vector: np.ndarray) -> str:
        """C statements setting struct `name` to the values of a parameter vector."""
        lines = []
        for f in self.fields:
            for k in range(f.size):
                lines.append(f"  {name}.{f.name}[{k}] = {c_literal(vector[f.offset + k])};")
        return "\n".join(lines)

    def c_check(self, vector: str, helpers: str) -> str:
        """C statements that return -1 when a field of the vector is unusable.

        `helpers` is the C prefix of the checking functions of ``ik_common.c.in``.
        """
        lines = []
        for f in self.fields:
            at = f"{vector} + {f.offset}"
            call = {"finite": f"{helpers}_all_finite({at}, {f.size})",
                    "pose": f"{helpers}_is_pose({at})",
                    "rotation": f"{helpers}_is_rotation({at}, 3)",
                    "direction": f"{helpers}_is_direction({at})",
                    "weight": f"{helpers}_all_weights({at}, {f.size})",
                    "tolerance": f"{helpers}_all_tolerances({at}, {f.size})"}[f.check]
            if f.size:
                lines.append(f"  if (!{call}) return -1;  /* {f.name} */")
        return "\n".join(lines)

    def describe(self) -> str:
        """A Markdown list of the fields (for the generated README)."""
        return "\n".join(f"- `{f.name}` ({f.size}: {f.doc}; {CHECKS[f.check]})"
                         for f in self.fields)
