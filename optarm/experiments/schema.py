"""The schema of problem files: typed TOML tables, problems, kinds, expectations.

A problem names a robot, what to do (an IK task, later trajectories and simulations), the
solver options, and an optional ``[expect]`` table that turns the problem set into a
regression suite. The format is documented in ``problems/README.md``. Numbers may be written
as expressions of ``pi`` (``"pi/3"``, ``"-pi"``, ``"2*pi"``).
"""

from __future__ import annotations

import ast
import math
import operator
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from optarm.errors import ProblemError
from optarm.robot import shared_robot

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["Reader", "Problem", "Outcome", "Kind", "Check", "expect_checks", "expression"]

_OPERATORS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
              ast.Div: operator.truediv, ast.Pow: operator.pow, ast.USub: operator.neg,
              ast.UAdd: operator.pos}


def expression(text: str) -> float:
    """Evaluate a numeric expression of numbers, pi, + - * / ** and parentheses."""
    def walk(node: ast.AST) -> float:
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)):
            return float(node.value)
        if isinstance(node, ast.Name) and node.id == "pi":
            return math.pi
        if isinstance(node, ast.BinOp) and type(node.op) in _OPERATORS:
            return _OPERATORS[type(node.op)](walk(node.left), walk(node.right))
        if isinstance(node, ast.UnaryOp) and type(node.op) in _OPERATORS:
            return _OPERATORS[type(node.op)](walk(node.operand))
        raise ValueError(text)
    value = walk(ast.parse(text, mode="eval").body)
    if not isinstance(value, float):   # (a negative number to a fractional power is complex)
        raise ValueError(text)
    return value


def read_toml(path: str | Path) -> dict[str, Any]:
    """The tables of a TOML file (problem, study or collision file).

    Args:
        path: the TOML file.

    Returns:
        The parsed file, {table or key: value}.

    Raises:
        ProblemError: an unreadable file, one that is not UTF-8 text, or a TOML syntax error
            (with its line), naming the file.
    """
    if Path(path).exists() and not Path(path).is_file():   # (a FIFO or a device would block)
        kind = "a folder" if Path(path).is_dir() else "not a regular file"
        raise ProblemError(f"{path}: cannot read: it is {kind}.")
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as error:
        raise ProblemError(f"{path}: cannot read: {error.strerror}") from None
    except UnicodeDecodeError as error:
        raise ProblemError(f"{path}: not UTF-8 text (byte {error.start}); TOML files are "
                           "UTF-8.") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ProblemError(f"{path}: TOML syntax error: {error}") from None


_EXPRESSION_LIMIT = 200
"""The longest expression a number may be written as [characters]."""


def _shown(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


@dataclass
class Reader:
    """Typed access to one TOML table, with errors that name the file and the key."""

    path: str
    table: str
    values: dict[str, Any]
    allowed: tuple[str, ...]
    used: set[str] = field(default_factory=set)

    def __post_init__(self):
        if not isinstance(self.values, dict):
            raise ProblemError(f"{self.path}: [{self.table}] must be a table (keys = values). "
                               f"Got {_shown(self.values)}.")
        unknown = sorted(set(self.values) - set(self.allowed))
        if unknown:
            raise ProblemError(f"{self.path}: unknown key(s) {unknown} in [{self.table}]; "
                               f"allowed: {', '.join(self.allowed)}.")

    def _where(self, key: str) -> str:
        return f"{self.path}: [{self.table}] {key}"

    def has(self, key: str) -> bool:
        """Whether the table sets `key`."""
        return key in self.values

    def number(self, key: str, default: float | None = None,
               positive: bool = False) -> float:
        """`key` as a float (a number or an expression of pi); `default` if absent.

        With `positive`, a value that is not > 0 is refused.
        """
        if key not in self.values:
            if default is None:
                raise ProblemError(f"{self._where(key)} is required (a number).")
            return default
        number = self.to_number(key, self.values[key])
        if positive and not number > 0:
            raise ProblemError(f"{self._where(key)} must be a number > 0. Got {number!r}.")
        return number

    def to_number(self, key: str, value: Any) -> float:
        """`value` (of `key`) as a float: a number or an expression of pi."""
        if isinstance(value, bool):
            raise ProblemError(f"{self._where(key)} must be a number. Got {value!r}.")
        number = None
        if isinstance(value, (int, float)):
            try:
                number = float(value)
            except OverflowError:   # an integer beyond the float range
                raise ProblemError(f"{self._where(key)} is beyond the float range. "
                                   f"Got {str(value)[:20]}...") from None
        elif isinstance(value, str) and len(value) <= _EXPRESSION_LIMIT:
            try:
                number = expression(value)
            except (ValueError, SyntaxError, ZeroDivisionError, OverflowError, RecursionError,
                    MemoryError):
                pass
        if number is None:
            raise ProblemError(f"{self._where(key)} must be a number or an expression of pi "
                               f"such as \"pi/3\". Got {_shown(value)}.")
        if math.isnan(number):
            raise ProblemError(f"{self._where(key)} must be a number, not nan.")
        return number

    def vector(self, key: str, size: int | None = None, default: Any = None) -> np.ndarray:
        """`key` as a float array (of `size` entries); `default` if absent."""
        if key not in self.values:
            if default is None:
                raise ProblemError(f"{self._where(key)} is required (a list of numbers).")
            return np.asarray(default, dtype=float)
        value = self.values[key]
        if not isinstance(value, list):
            raise ProblemError(f"{self._where(key)} must be a list of numbers. Got {value!r}.")
        out = np.array([self.to_number(key, v) for v in value])
        if size is not None and out.size != size:
            raise ProblemError(f"{self._where(key)} must have {size} entries. Got {out.size}.")
        return out

    def matrix(self, key: str, columns: int, min_rows: int = 1) -> np.ndarray:
        """`key` as a (rows, columns) float array from a list of lists of numbers."""
        rows = self.values.get(key)
        if not isinstance(rows, list) or len(rows) < min_rows or \
                not all(isinstance(r, list) and len(r) == columns for r in rows):
            raise ProblemError(f"{self._where(key)} must be a list of at least {min_rows} "
                               f"lists of {columns} numbers.")
        return np.array([[self.to_number(key, v) for v in r] for r in rows])

    def integer(self, key: str, default: int | None = None, minimum: int | None = None,
                maximum: int | None = None) -> int:
        """`key` as an int within [minimum, maximum] (either optional); `default` if absent."""
        value = self.values.get(key, default)
        if value is None or isinstance(value, bool) or not isinstance(value, int):
            raise ProblemError(f"{self._where(key)} must be an integer. Got {_shown(value)}.")
        if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
            bound = (f"in [{minimum}, {maximum:,}]" if minimum is not None and maximum is not None
                     else f">= {minimum}" if minimum is not None else f"<= {maximum:,}")
            raise ProblemError(f"{self._where(key)} must be an integer {bound}. "
                               f"Got {_shown(value)}.")
        return value

    def boolean(self, key: str, default: bool = False) -> bool:
        """`key` as a bool; `default` if absent."""
        value = self.values.get(key, default)
        if not isinstance(value, bool):
            raise ProblemError(f"{self._where(key)} must be true or false. Got {value!r}.")
        return value

    def string(self, key: str, default: str | None = None, choices: Any = None) -> str:
        """`key` as a string (one of `choices`); `default` if absent."""
        value = self.values.get(key, default)
        if not isinstance(value, str):
            raise ProblemError(f"{self._where(key)} must be a string. Got {value!r}.")
        if choices is not None and value not in choices:
            raise ProblemError(f"{self._where(key)} must be one of {', '.join(choices)}. "
                               f"Got {value!r}.")
        return value


@dataclass
class Problem:
    """A problem read from a file: its tables, already checked for unknown keys."""

    path: str
    name: str
    kind: str
    robot_name: str
    description: str
    tables: dict[str, dict[str, Any]]
    allowed: dict[str, tuple[str, ...]] = field(default_factory=dict)
    """The kind's tables and their allowed keys."""

    def reader(self, table: str) -> Reader:
        """Typed access to one of the problem's tables (empty when the file has none)."""
        return Reader(self.path, table, self.tables.get(table, {}), self.allowed[table])

    def readers(self, table: str) -> list[Reader]:
        """Typed access to each entry of an array of tables (``[[tasks]]``), in order."""
        entries = self.tables.get(table, [])
        if not isinstance(entries, list):
            raise ProblemError(f"{self.path}: '{table}' must be an array of tables "
                               f"([[{table}]]).")
        return [Reader(self.path, f"{table}[{k}]", entry, self.allowed[table])
                for k, entry in enumerate(entries)]

    def robot(self) -> Robot:
        """The problem's robot (loaded once per process and shared by its problems)."""
        return shared_robot(self.robot_name)


@dataclass
class Check:
    """One expectation: what was asked, what was found, whether it holds."""

    key: str
    expected: Any
    actual: Any
    ok: bool


@dataclass
class Outcome:
    """The result of running a problem.

    Attributes:
        problem: the problem.
        result: the solver's result object (an `IKResult`, a trajectory, a simulation log).
        summary: the table row: {"method", "status", "iterations", "error", ...}.
        checks: the expectations and whether each held.
    """

    problem: Problem
    result: Any
    summary: dict[str, Any]
    checks: list[Check]
    run_time: float = 0.0

    @property
    def passed(self) -> bool:
        """Whether every expectation held."""
        return all(c.ok for c in self.checks)


@dataclass(frozen=True)
class Kind:
    """A problem kind: its tables with their allowed keys, how to run, plot and show it."""

    tables: dict[str, tuple[str, ...]]  # the "expect" table's keys are the checks it allows
    run: Callable[[Problem], tuple[Any, dict[str, Any]]]
    plot: Callable[[Outcome, Path], Path] | None = None
    scene: Callable[[Outcome], Any] | None = None
    arrays: tuple[str, ...] = ()  # tables written as arrays of tables ([[tasks]])


def expect_checks(problem: Problem, summary: dict[str, Any]) -> list[Check]:
    """Evaluate the [expect] table against the summary row."""
    reader = problem.reader("expect")
    checks = []
    for key, expected in reader.values.items():
        if key in ("lower", "upper"):  # parameters of a check, not checks
            continue
        if key.startswith("max_") or key.startswith("min_"):
            field_name = key[4:]
            actual = summary.get(field_name)
            bound = reader.number(key)
            ok = actual is not None and (actual <= bound if key.startswith("max_")
                                         else actual >= bound)
            checks.append(Check(key, bound, actual, bool(ok)))
        else:
            actual = summary.get(key)
            checks.append(Check(key, expected, actual, actual == expected))
    return checks
