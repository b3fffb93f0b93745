"""Tables that declare a compiled program's facts once: its structs and its statuses.

A compiled program (an IK solve, a control tick) has options, an info record and statuses
that its C, its Python bindings, its defaults, its validation and its documentation all need.
Each is declared once here, as a table, and every other form is generated from it:

- a `Struct` of `Member` s: the C ``typedef struct``, the ctypes mirror, the C function that
  fills the defaults, the C check of the values (from each member's `Check`), and a Markdown
  list for the generated README;
- a `StatusTable`: the C enum, the code-to-`Status` map, each status's meaning and hint.

A member's `Check` validates a value in Python (an `InputError` naming it) and writes the C
condition that refuses it, so the two can never disagree.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from optarm._validate import as_float, as_int
from optarm.errors import InputError
from optarm.status import Status

__all__ = ["Check", "Member", "Struct", "StatusRow", "StatusTable", "c_literal", "C_INT_MAX",
           "UINT64_MAX", "POSITIVE", "NON_NEGATIVE", "BUDGET", "FRACTION", "GAIN", "COUNT",
           "SEED", "FLAG", "FINITE", "POSITIVE_OR_INF", "ANY"]

C_INT_MAX = 2**31 - 1
"""The largest count of the compiled programs' options: a C int."""
UINT64_MAX = 2**64 - 1
"""The largest seed: a uint64_t."""


def c_literal(x: float) -> str:
    """A number as a C literal (±HUGE_VAL for ±inf)."""
    if x == math.inf:
        return "HUGE_VAL"
    if x == -math.inf:
        return "-HUGE_VAL"
    return repr(float(x))


@dataclass(frozen=True)
class Check:
    """What values a member takes: checked in Python and in C from this one rule.

    Attributes:
        kind: "float", "int", "bool" or "any" (no check).
        low, high: the bounds (None: unbounded on that side).
        open_low, open_high: a bound itself is excluded.
        infinite: +inf is allowed (a float: "none", e.g. no time budget).
    """

    kind: str
    low: float | None = None
    high: float | None = None
    open_low: bool = False
    open_high: bool = False
    infinite: bool = False

    def describe(self) -> str:
        """The rule in words, as the messages say it ("a float >= 0", "an integer in [0, 5]")."""
        if self.kind == "bool":
            return "True or False"
        if self.kind == "int":
            return f"an integer in [{int(self.low)}, {int(self.high)}]"
        if self.low is not None and self.high is not None:
            return (f"a float in {'(' if self.open_low else '['}{self.low:g}, "
                    f"{self.high:g}{')' if self.open_high else ']'}")
        if self.low is not None:
            return f"a float {'>' if self.open_low else '>='} {self.low:g}"
        return "a finite float"

    def python(self, name: str, value: Any, where: str) -> Any:
        """`value` checked and converted (float, int or bool).

        Raises:
            InputError: "The '<name>' option of <where> must be <rule>. Got <value>."
        """
        if self.kind == "any":
            return value
        if self.kind == "bool":
            if not isinstance(value, (bool, np.bool_)):
                raise InputError(f"The '{name}' option of {where} must be True or False. "
                                 f"Got {value!r}.")
            return bool(value)
        if self.kind == "int":
            return as_int(name, value, where, minimum=int(self.low), maximum=int(self.high))
        if self.infinite and isinstance(value, (float, int)) and value == math.inf:
            return math.inf
        number = as_float(name, value, where, minimum=self.low, strict=self.open_low)
        if self.high is not None and (number > self.high
                                      or (self.open_high and number == self.high)):
            raise InputError(f"The '{name}' option of {where} must be {self.describe()}. "
                             f"Got {value!r}.")
        return number

    def c_bad(self, x: str) -> str:
        """A C condition on the expression `x` that is true when the value is refused."""
        if self.kind in ("any", "bool"):
            return "0"
        if self.kind == "int":
            if self.high >= UINT64_MAX:   # (a uint64_t takes every value)
                return "0"
            return f"{x} < {int(self.low)}" + ("" if self.high >= C_INT_MAX else
                                              f" || {x} > {int(self.high)}")
        parts = []
        if self.low is not None:
            parts.append(f"!({x} {'>' if self.open_low else '>='} {c_literal(self.low)})")
        if self.high is not None:
            parts.append(f"!({x} {'<' if self.open_high else '<='} {c_literal(self.high)})")
        if not self.infinite:
            parts.append(f"!isfinite({x})")
        elif self.low is None:
            parts.append(f"isnan({x})")
        return " || ".join(parts)


POSITIVE = Check("float", 0.0, open_low=True)
NON_NEGATIVE = Check("float", 0.0)
BUDGET = Check("float", 0.0, infinite=True)
POSITIVE_OR_INF = Check("float", 0.0, open_low=True, infinite=True)
FRACTION = Check("float", 0.0, 1.0, open_low=True, open_high=True)
GAIN = Check("float", 0.0, 1.0, open_low=True)
COUNT = Check("int", 0, C_INT_MAX)
SEED = Check("int", 0, UINT64_MAX)
FLAG = Check("bool")
FINITE = Check("float")
ANY = Check("any")

_C_TYPES = {"double": ctypes.c_double, "int": ctypes.c_int, "uint64_t": ctypes.c_uint64}


@dataclass(frozen=True)
class Member:
    """One member of a C struct.

    Attributes:
        name: the C member.
        c_type: "double", "int" or "uint64_t".
        doc: what it is (the header's comment, the README).
        size: None (a scalar), or the key of its length in the sizes a struct is written
            for (e.g. "nq": one per joint).
        default: its default (a number; for an array, one for every entry), or None when the
            program gives it (from the robot: `Struct.c_defaults` takes its values).
        check: the rule of its values (C and Python).
        python: the name of the option it comes from in Python, when it has one.
    """

    name: str
    c_type: str
    doc: str
    size: str | None = None
    default: float | None = None
    check: Check = ANY
    python: str | None = None


@dataclass(frozen=True)
class Struct:
    """A C struct declared once: members in order.

    Args:
        members: its `Member` s.
        extra_checks: C statements (``if (...) return -1;``) for rules across members (limits
            in order, say), written after the members' own checks; ``o`` is the struct.
    """

    members: tuple[Member, ...]
    extra_checks: tuple[str, ...] = ()
    _by_name: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_by_name", {m.name: m for m in self.members})

    def member(self, name: str) -> Member:
        """The member `name`."""
        return self._by_name[name]

    def c_typedef(self, type_name: str, sizes: dict[str, int]) -> str:
        """``typedef struct { ... } type_name;`` with one commented line per member."""
        lines = []
        for m in self.members:
            length = "" if m.size is None else f"[{max(sizes[m.size], 1)}]"
            lines.append(f"  {m.c_type} {m.name}{length};  /* {m.doc} */")
        return "typedef struct {\n" + "\n".join(lines) + f"\n}} {type_name};\n"

    def ctypes(self, name: str, sizes: dict[str, int]) -> type[ctypes.Structure]:
        """The ctypes mirror of the struct for `sizes`."""
        fields = []
        for m in self.members:
            kind = _C_TYPES[m.c_type]
            fields.append((m.name, kind if m.size is None else kind * max(sizes[m.size], 1)))
        return type(name, (ctypes.Structure,), {"_fields_": fields})

    def fill(self, instance: ctypes.Structure, values: dict[str, Any]) -> ctypes.Structure:
        """Set the members of a ctypes instance (`ctypes`) by name; a number fills an array."""
        for name, value in values.items():
            member = self._by_name[name]
            if member.size is None:
                setattr(instance, name, int(value) if member.c_type != "double" else value)
            else:
                array = getattr(instance, name)
                array[:] = np.broadcast_to(np.asarray(value, dtype=float),
                                           (len(array),)).tolist()
        return instance

    def c_defaults(self, variable: str, sizes: dict[str, int],
                   given: dict[str, Sequence[float] | float] | None = None) -> str:
        """C statements setting `variable` (a struct) to the defaults.

        `given` overrides a member's default (and gives those without one): a number, or a
        sequence of numbers for an array.
        """
        given = given or {}
        lines = []
        for m in self.members:
            value = given.get(m.name, m.default)
            if value is None:
                raise ValueError(f"the member {m.name} needs a value (it has no default)")
            if m.size is None:
                lines.append(f"  {variable}.{m.name} = {_c_value(m, value)};")
                continue
            values = np.broadcast_to(np.asarray(value, dtype=float), (sizes[m.size],))
            if len(set(values.tolist())) <= 1:
                if sizes[m.size]:
                    lines.append(f"  for (j = 0; j < {sizes[m.size]}; ++j) {variable}.{m.name}[j]"
                                 f" = {_c_value(m, values[0])};")
            else:
                lines += [f"  {variable}.{m.name}[{k}] = {_c_value(m, x)};"
                          for k, x in enumerate(values)]
        return "\n".join(lines)

    def c_checks(self, pointer: str, sizes: dict[str, int]) -> str:
        """C statements that ``return -1`` when a member of ``*pointer`` is refused."""
        lines = []
        for m in self.members:
            if m.size is None:
                bad = m.check.c_bad(f"{pointer}->{m.name}")
                if bad != "0":
                    lines.append(f"  if ({bad}) return -1;  /* {m.name} */")
            elif (bad := m.check.c_bad(f"{pointer}->{m.name}[j]")) != "0" and sizes[m.size]:
                lines.append(f"  for (j = 0; j < {sizes[m.size]}; ++j) if ({bad}) return -1;"
                             f"  /* {m.name} */")
        lines += [f"  {line}" for line in self.extra_checks]
        return "\n".join(lines)

    def describe(self) -> str:
        """A Markdown list of the members: name, what it is, its rule and default."""
        out = []
        for m in self.members:
            rule = "" if m.check.kind == "any" else f"; {m.check.describe()}"
            default = "" if m.default is None else f"; default {_shown(m.default)}"
            out.append(f"- `{m.name}`{'' if m.size is None else '[' + m.size + ']'}: "
                       f"{m.doc}{rule}{default}")
        return "\n".join(out)


def _c_value(member: Member, value: float) -> str:
    if member.c_type == "double":
        return c_literal(float(value))
    return str(int(value))


def _shown(value: float) -> str:
    return "none (HUGE_VAL)" if value == math.inf else f"{value:g}"


@dataclass(frozen=True)
class StatusRow:
    """One status of a program: its C code and name, meaning and hint.

    Attributes:
        status: the `Status`.
        code: its C code (>= 0: an outcome; < 0: refused inputs).
        c_name: its enumerator after the program's prefix (e.g. "SOLVED").
        meaning: what it means (the header's comment and the documentation).
        hint: what to tune when a solve ends so (for the warning; "" for none).
    """

    status: Status
    code: int
    c_name: str
    meaning: str
    hint: str = ""


class StatusTable:
    """The statuses of one compiled program, declared once.

    Args:
        rows: the `StatusRow` s.
    """

    def __init__(self, rows: Sequence[StatusRow]):
        self.rows = tuple(rows)
        self.of_code: dict[int, Status] = {r.code: r.status for r in self.rows}
        self.code: dict[Status, int] = {r.status: r.code for r in self.rows}
        self.meaning: dict[Status, str] = {r.status: r.meaning for r in self.rows}
        self.hint: dict[Status, str] = {r.status: r.hint for r in self.rows}
        if len(self.of_code) != len(self.rows) or len(self.code) != len(self.rows):
            raise ValueError("a status table needs one row per status and per code")

    def __iter__(self):
        return iter(self.rows)

    def status(self, code: int) -> Status:
        """The status of a C code (an unknown code is SOLVER_FAILED)."""
        return self.of_code.get(int(code), Status.SOLVER_FAILED)

    def c_enum(self, enum_name: str, prefix: str) -> str:
        """``enum enum_name { PREFIX_NAME = code, ... };`` with each meaning as a comment."""
        lines = [f"  {prefix}_{r.c_name} = {r.code}{',' if k < len(self.rows) - 1 else ''}"
                 f"  /* {r.meaning} */" for k, r in enumerate(self.rows)]
        return f"enum {enum_name} {{\n" + "\n".join(lines) + "\n};\n"

    def describe(self, prefix: str) -> str:
        """A Markdown list: enumerator, code, meaning."""
        return "\n".join(f"- `{prefix}_{r.c_name}` ({r.code}, \"{r.status}\"): {r.meaning}"
                         for r in self.rows)
