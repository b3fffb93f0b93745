"""C identifiers: the names CasADi functions and generated C symbols may carry."""

from __future__ import annotations

import re

from optarm.errors import InputError

__all__ = ["c_name", "check_identifier"]

_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def c_name(name: str) -> str:
    """A C identifier made from `name` (used for CasADi function names)."""
    ident = re.sub(r"\W", "_", name)
    return ident if ident[:1].isalpha() or ident[:1] == "_" else "_" + ident


def check_identifier(kind: str, name: str) -> str:
    """Return `name` if it is a C identifier, else raise `InputError` (before writing files)."""
    if not isinstance(name, str) or not _IDENTIFIER.match(name):
        raise InputError(f"The {kind} '{name}' is not a C identifier (letters, digits and '_', "
                         "not starting with a digit).")
    return name
