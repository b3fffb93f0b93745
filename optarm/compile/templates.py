"""The C templates of the compiled programs, and how they are filled in.

Every template lives in ``optarm/compile/c/``: what the programs share (``base.c.in``: the
clock and checks of numbers; ``qp.c.in``: optarm's box QP and its dual active-set QP), the
whole IK solve (``ik_*.c.in``), the control tick (``tick*.c.in``) and retiming (``topp.c``).
A program fills ``@KEY@`` placeholders with values computed from its tables and kernels
(`fill` refuses a placeholder left unfilled); kernel inputs and outputs are filled in by name
(`slots`), never by position.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from pathlib import Path

import casadi as ca

__all__ = ["TEMPLATES", "template", "fill", "slots", "helper_flags", "HELPER_FLAGS"]

TEMPLATES = Path(__file__).parent / "c"
"""The folder of the templates."""

_PLACEHOLDER = re.compile(r"@[A-Za-z_][A-Za-z0-9_]*@")


def template(name: str) -> str:
    """The text of the template `name` (e.g. "ik_problem.c.in")."""
    return (TEMPLATES / name).read_text()


def fill(text: str, values: dict[str, object]) -> str:
    """The template with every ``@KEY@`` replaced; a placeholder left unfilled is a bug.

    Raises:
        RuntimeError: a placeholder of the template has no value.
    """
    for key, value in values.items():
        text = text.replace(f"@{key}@", str(value))
    left = sorted(set(_PLACEHOLDER.findall(text)))
    if left:
        raise RuntimeError(f"unfilled placeholders in a C template: {left}")
    return text


def slots(alias: str, f: ca.Function) -> dict[str, object]:
    """``{alias}`` (the C name) and ``{alias}_IN_<name>``, ``{alias}_OUT_<name>`` indices."""
    out: dict[str, object] = {alias: f.name(), f"{alias}_FN": f.name()}
    out.update({f"{alias}_IN_{f.name_in(i)}": i for i in range(f.n_in())})
    out.update({f"{alias}_OUT_{f.name_out(i)}": i for i in range(f.n_out())})
    return out


HELPER_FLAGS = ("NEED_WEIGHTS", "NEED_TOLERANCES", "NEED_ROTATION", "NEED_POSE",
                "NEED_DIRECTION", "NEED_BOX", "NEED_BOX_COLD", "NEED_ROWS", "NEED_CONVEXIFY")
"""The switches of the shared helpers (``base.c.in``, ``qp.c.in``): only those a file uses
are written (the generated C builds with -Wall -Wextra -Werror)."""


def helper_flags(checks: Iterable[str], *, box: bool, box_cold: bool, rows: bool,
                 convexify: bool) -> dict[str, int]:
    """The `HELPER_FLAGS` of a file: from the parameter checks its layouts use and its QPs.

    Args:
        checks: the `optarm.ik.layout.CHECKS` keys of its parameter fields.
        box: it solves box QPs from a working set.
        box_cold: it solves box QPs from scratch.
        rows: it solves QPs with general rows (the dual active set).
        convexify: it shifts an indefinite Hessian.
    """
    checks = set(checks)
    return {"NEED_WEIGHTS": int("weight" in checks), "NEED_TOLERANCES": int("tolerance" in checks),
            "NEED_ROTATION": int(bool(checks & {"pose", "rotation"})),
            "NEED_POSE": int("pose" in checks), "NEED_DIRECTION": int("direction" in checks),
            "NEED_BOX": int(box), "NEED_BOX_COLD": int(box_cold), "NEED_ROWS": int(rows),
            "NEED_CONVEXIFY": int(convexify)}
