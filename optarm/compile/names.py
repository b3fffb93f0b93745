"""C identifiers: the names CasADi functions and generated C symbols may carry.

CasADi's rule for a function name: a letter, then letters, digits and non-consecutive
underscores, and not one of its keywords. optarm's names join pieces with "_" (``fk_<frame>``,
``<prefix>_<function>``), so a piece must also not start or end with an underscore.
"""

from __future__ import annotations

import hashlib
import re

from optarm.errors import InputError

__all__ = ["c_name", "check_identifier", "is_identifier"]

_PIECE = re.compile(r"^[A-Za-z][A-Za-z0-9]*(?:_[A-Za-z0-9]+)*$")
_KEYWORDS = {"null", "jac", "hess"}
_LONGEST = 48  # longer names are cut, with a hash that keeps them apart


def is_identifier(name: object) -> bool:
    """Whether `name` is a name piece CasADi and C accept (see the module docstring)."""
    return isinstance(name, str) and bool(_PIECE.match(name)) and name not in _KEYWORDS


def c_name(name: str) -> str:
    """A valid name piece made from any `name` (a frame, a robot).

    Runs of other characters become one underscore; a name that had to change, or is longer
    than 48 characters, also gets 8 hex digits of its hash, so that two names never meet.

    Args:
        name: any string.

    Returns:
        `name` itself when it is a valid piece of at most 48 characters, else its cleaned
        piece (cut to 48 characters) with ``_<8 hex digits>``.
    """
    piece = re.sub(r"[^A-Za-z0-9]+", "_", name).strip("_")
    if not piece or not piece[0].isalpha():
        piece = "n_" + piece if piece else "n"
    if piece == name and len(piece) <= _LONGEST and name not in _KEYWORDS:
        return piece
    digest = hashlib.sha256(name.encode()).hexdigest()[:8]
    return f"{piece[:_LONGEST]}_{digest}"


MAX_FILE_NAME = 200
"""The longest name that names files (``<name>.c``; file names are at most 255 bytes)."""


def check_identifier(kind: str, name: str, names_files: bool = False) -> str:
    """Return `name` if it is a valid name piece, else raise `InputError` (before writing files).

    Args:
        kind: what `name` is (e.g. "prefix"), for the message.
        name: the name to check.
        names_files: `name` names files, so it is at most `MAX_FILE_NAME` characters.

    Returns:
        `name`, unchanged.

    Raises:
        InputError: `name` is not a valid name piece (`is_identifier`), or too long.
    """
    if names_files and isinstance(name, str) and len(name) > MAX_FILE_NAME:
        raise InputError(f"The {kind} is {len(name)} characters long; at most {MAX_FILE_NAME} "
                         f"(it names files: <{kind}>.c).")
    if not is_identifier(name):
        raise InputError(f"The {kind} '{name}' is not a C identifier as CasADi takes them: a "
                         "letter, then letters, digits and single underscores, not ending in "
                         "one (and not 'null', 'jac' or 'hess').")
    return name
