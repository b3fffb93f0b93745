"""C code generation of the symbolic model's functions, and compiled libraries.

`generate` writes C sources that compile on their own (CasADi's standard C API, no CasADi
needed); `compile` builds and loads a shared library whose methods match `Robot`'s; `jit` is
what optarm's solvers use internally: a `casadi.Function` compiled once and cached on disk.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

from optarm.errors import CompilerError, InputError

__all__ = ["jit", "jit_enabled", "cache_dir", "compiler", "FLAGS"]

FLAGS = ("-O3", "-fPIC", "-shared")
"""Flags of every shared library optarm compiles."""

_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def check_identifier(kind: str, name: str) -> str:
    """Return `name` if it is a C identifier, else raise `InputError` (before any file is written)."""
    if not isinstance(name, str) or not _IDENTIFIER.match(name):
        raise InputError(f"The {kind} '{name}' is not a C identifier (letters, digits and '_', "
                         "not starting with a digit).")
    return name


def compiler() -> str:
    """Path of the C compiler: $CC, else cc.

    Raises:
        CompilerError: no such compiler on the PATH.
    """
    name = os.environ.get("CC", "cc")
    path = shutil.which(name)
    if path is None:
        raise CompilerError(f"No C compiler found: '{name}' is not on the PATH. Install one "
                            "(e.g. apt-get install gcc) or set CC to its path.")
    return path


def jit_enabled() -> bool:
    """Whether solvers compile their hot functions: a C compiler exists and OPTARM_JIT != "0"."""
    if os.environ.get("OPTARM_JIT", "1") == "0":
        return False
    try:
        compiler()
    except CompilerError:
        return False
    return True


def cache_dir() -> Path:
    """Where compiled libraries are cached: $OPTARM_CACHE_DIR, else ~/.cache/optarm."""
    root = os.environ.get("OPTARM_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "optarm")
    return Path(root)


def _key(*parts: str) -> str:
    digest = hashlib.sha256()
    for part in parts:
        digest.update(part.encode())
        digest.update(b"\0")
    return digest.hexdigest()[:20]


def build_library(functions: list[ca.Function], name: str, directory: Path,
                  flags: tuple[str, ...] = FLAGS) -> Path:
    """Generate C for `functions` into `directory`/`name`.c and compile `name`.so.

    The compiler is called with an argument list (no shell); the library is written to a
    temporary name and moved into place, so a concurrent reader never sees half a file.
    """
    check_identifier("library name", name)
    cc = compiler()
    directory.mkdir(parents=True, exist_ok=True)
    gen = ca.CodeGenerator(f"{name}.c", {"with_header": True})
    for f in functions:
        gen.add(f)
    gen.generate(str(directory) + os.sep)
    source = directory / f"{name}.c"
    library = directory / f"{name}.so"
    fd, tmp = tempfile.mkstemp(suffix=".so", dir=directory)
    os.close(fd)
    proc = subprocess.run([cc, *flags, str(source), "-o", tmp, "-lm"],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        os.unlink(tmp)
        raise CompilerError(f"The C compiler '{cc}' failed on {source}:\n{proc.stderr.strip()}")
    os.replace(tmp, library)
    return library


def jit(function: ca.Function) -> ca.Function:
    """`function` compiled to C and loaded back (`casadi.external`), cached on disk.

    The cache key hashes the serialized function, the CasADi version, the compiler and the
    flags, so a changed model or toolchain never reuses a stale library.

    Raises:
        CompilerError: no compiler, or the compilation failed.
    """
    name = function.name()
    key = _key(function.serialize(), ca.__version__, compiler(), *FLAGS)
    directory = cache_dir() / f"{name}_{key}"
    library = directory / f"{name}.so"
    if not library.exists():
        build_library([function], name, directory)
    return ca.external(name, str(library))
