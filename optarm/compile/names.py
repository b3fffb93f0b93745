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
_C_RESERVED = frozenset("""
    auto break case char const continue default do double else enum extern float for goto if
    inline int long register restrict return short signed sizeof static struct switch typedef
    union unsigned void volatile while bool true false NULL EOF NAN INFINITY HUGE_VAL errno
    stdin stdout stderr asm class delete new operator private protected public template this
    throw try catch virtual namespace using friend explicit mutable typename
""".split())
"""Words a C99 compiler (or C++, reading the exported header) or the standard headers the
generated C includes reserve: a name piece that is one is mangled by `c_name`."""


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
        `name` itself when it is a valid piece of at most 48 characters and no reserved word
        of C (`_C_RESERVED`) or CasADi, else its cleaned
        piece (cut to 48 characters) with ``_<8 hex digits>``.
    """
    piece = re.sub(r"[^A-Za-z0-9]+", "_", name).strip("_")
    if not piece or not piece[0].isalpha():
        piece = "n_" + piece if piece else "n"
    if piece == name and len(piece) <= _LONGEST and name not in _KEYWORDS \
            and name not in _C_RESERVED:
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
