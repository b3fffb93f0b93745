"""The compile cache: a `casadi.Function` compiled to C once, loaded back, cached on disk.

`jit` is what optarm's solvers and the `Robot` use internally; `fast` is `jit` when a C
compiler is available (and ``OPTARM_JIT`` is not "0"), else the function itself, evaluated by
CasADi's virtual machine. Libraries live in `cache_dir()`, keyed by `cache_key` of everything
that changes the binary.
"""

from __future__ import annotations

import functools
import hashlib
import os
import shutil
import tempfile
import warnings
from pathlib import Path

import casadi as ca

from optarm.compile import store
from optarm.compile.background import (
    in_background,
    level_override,
    run_compiler,
    sized_flags,
    submit,
)
from optarm.compile.evaluator import CheckedEvaluator, Evaluator
from optarm.compile.names import check_identifier
from optarm.errors import CacheWarning, CompilerError

__all__ = ["FLAGS", "compiler", "jit_enabled", "cache_dir", "cache_key", "build_library", "jit",
           "fast", "fast_evaluator", "fast_checked", "write_c", "cached_library", "stored_library",
           "library_in_store",
           "C_PRELUDE"]

C_PRELUDE = """#define _POSIX_C_SOURCE 199309L  /* clock_gettime */
#if defined(__GNUC__)
#pragma GCC diagnostic ignored "-Wunused-parameter"  /* CasADi's generated signatures */
#endif
"""
"""What optarm puts before CasADi's generated C: it then builds with -std=c99 -Wall -Wextra."""

FLAGS = ("-O3", "-fPIC", "-shared")
"""Flags of every shared library optarm compiles."""

def compiler() -> str:
    """Path of the C compiler: $CC, else cc.

    Returns:
        The compiler's path, found on the PATH.

    Raises:
        CompilerError: no such compiler on the PATH.
    """
    name = os.environ.get("CC", "cc")
    path = _which(name)
    if path is None:
        raise CompilerError(f"No C compiler found: '{name}' is not on the PATH. Install one "
                            "(e.g. apt-get install gcc) or set CC to its path.")
    return path


@functools.lru_cache(maxsize=16)
def _which(name: str) -> str | None:
    return shutil.which(name)  # looked up once per process and name


def jit_enabled() -> bool:
    """Whether solvers compile their hot functions: a C compiler exists and OPTARM_JIT != "0".

    Returns:
        True when compiling is enabled.
    """
    return _jit_enabled(os.environ.get("OPTARM_JIT", "1"), os.environ.get("CC", "cc"))


@functools.lru_cache(maxsize=16)
def _jit_enabled(switch: str, cc: str) -> bool:
    return switch != "0" and _which(cc) is not None


def cache_dir() -> Path:
    """Where compiled libraries are cached: $OPTARM_CACHE_DIR, else ~/.cache/optarm.

    A directory that is unsafe or unusable is replaced by a private temporary one, with one
    warning (`optarm.compile.store`).

    Returns:
        The cache's root folder.
    """
    return store.root()


def cache_key(*parts: str) -> str:
    """A short hex digest of `parts` (the serialized functions, versions, compiler, flags).

    Args:
        *parts: the strings to hash, in order.

    Returns:
        The first 20 hex digits of their SHA-256.
    """
    digest = hashlib.sha256()
    override = level_override()   # (builds at another level are other builds)
    for part in (*parts, *([] if override is None else [f"OPTARM_OPT={override}"])):
        digest.update(part.encode())
        digest.update(b"\0")
    return digest.hexdigest()[:20]


def write_c(functions: list[ca.Function], name: str, directory: Path, source: str = "",
            header: str = "") -> tuple[Path, Path]:
    """Write CasADi's C code of `functions` as `directory`/`name`.c and .h, with extra code.

    `C_PRELUDE` goes first; `source` is appended to the .c file (it may call the functions)
    and `header` to the .h file, inside its ``extern "C"`` block.

    Args:
        functions: the CasADi functions to generate.
        name: the files' name (a C identifier).
        directory: the folder to write into (created).
        source: extra C appended to the .c file.
        header: extra declarations appended to the .h file.

    Returns:
        (the .c file's path, the .h file's path).

    Raises:
        InputError: `name` is not a C identifier.
    """
    check_identifier("library name", name, True)
    directory.mkdir(parents=True, exist_ok=True)
    gen = ca.CodeGenerator(f"{name}.c", {"with_header": True})
    for f in functions:
        gen.add(f)
    gen.generate(os.path.join(str(directory), ""))   # (one separator, also for "/")
    c_path, h_path = directory / f"{name}.c", directory / f"{name}.h"
    c_path.write_text(C_PRELUDE + c_path.read_text() + source)
    if header:
        text = h_path.read_text()
        closing = text.rfind("#ifdef __cplusplus")
        h_path.write_text(text[:closing] + header + "\n" + text[closing:])
    return c_path, h_path


def build_library(functions: list[ca.Function], name: str, directory: Path,
                  flags: tuple[str, ...] = FLAGS, source: str = "", header: str = "",
                  companions: tuple[tuple[str, str], ...] = ()) -> Path:
    """Generate C for `functions` (and `source`, see `write_c`) and compile `name`.so.

    `companions` are more C files, (name, text), written beside it and compiled into the same
    library (`flags` carry what they need, e.g. include folders). The compiler is called with
    an argument list (no shell); the library is written to a temporary name and moved into
    place, so a concurrent reader never sees half a file.

    Args:
        functions: the CasADi functions to compile.
        name: the library's name (a C identifier): ``name.c``, ``name.h``, ``name.so``.
        directory: the folder to write into.
        flags: the compiler's flags.
        source: extra C appended to the .c file.
        header: extra declarations appended to the .h file.
        companions: more C files, (file name, text), compiled into the library.

    Returns:
        The path of `directory`/`name`.so.

    Raises:
        CompilerError: no compiler, or the compilation failed.
    """
    cc = compiler()
    source, _ = write_c(functions, name, directory, source, header)
    extra = []
    for file_name, text in companions:
        (directory / file_name).write_text(text)
        extra.append(str(directory / file_name))
    library = directory / f"{name}.so"
    fd, tmp = tempfile.mkstemp(suffix=".so", dir=directory)
    os.close(fd)
    flags = sized_flags(flags, Path(source).read_text())
    proc = run_compiler([cc, *flags, f"-I{directory}", str(source), *extra, "-o", tmp, "-lm"])
    if proc.returncode != 0:
        os.unlink(tmp)
        raise CompilerError(f"The C compiler '{cc}' failed on {source}:\n{proc.stderr.strip()}")
    os.replace(tmp, library)
    return library


def fast(function: ca.Function) -> ca.Function:
    """`jit(function)` when compiling is enabled (`jit_enabled`), else the function itself.

    It compiles before returning, whatever the size; `fast_evaluator` follows the background
    policy (`optarm.compile.background`).

    Args:
        function: the CasADi function.

    Returns:
        The compiled function (`jit`), or `function` itself.

    Raises:
        CompilerError: the compilation failed.
    """
    return jit(function) if jit_enabled() else function


def fast_evaluator(function: ca.Function, compiled: bool = True,
                   robot: str | None = None) -> Evaluator:
    """An `Evaluator` of `function`, compiled under the policy of `optarm.compile.background`.

    A small function is compiled first (`jit`); a large one is evaluated by CasADi's virtual
    machine at once and switches to its compiled library when the background build is done.
    `compiled=False` never compiles (what runs only while another build is under way);
    `robot` names the robot in the cache's manifest.

    Args:
        function: the CasADi function; every output must be dense.
        compiled: whether it may be compiled.
        robot: the robot's name in the cache's manifest (None: none).

    Returns:
        An `Evaluator` of `function` (that switches to its compiled library when it is built).
    """
    return Evaluator(*_under_policy(function, compiled, robot))


def fast_checked(function: ca.Function, where: str, compiled: bool = True) -> CheckedEvaluator:
    """`fast_evaluator` of a `with_finite_flag` function, as a `CheckedEvaluator`.

    Args:
        function: a `with_finite_flag` function whose inputs are all vectors.
        where: the name of the caller, in the `InputError` of an invalid argument.
        compiled: whether it may be compiled.

    Returns:
        A `CheckedEvaluator` of `function`.
    """
    evaluated, upgrade = _under_policy(function, compiled, None)
    return CheckedEvaluator(evaluated, where, upgrade)


def _under_policy(function: ca.Function, compiled: bool, robot: str | None):
    """(the function to evaluate now, the background build that replaces it, or None)."""
    if not compiled or not jit_enabled():
        return function, None
    if not in_background([function]):
        return jit(function, robot), None
    return function, submit(("jit", function.name(), cache_key(function.serialize())),
                            function.name(), lambda: jit(function, robot))


def jit(function: ca.Function, robot: str | None = None) -> ca.Function:
    """`function` compiled to C and loaded back (`casadi.external`), cached on disk.

    The cache key hashes the serialized function, the CasADi version, the compiler and the
    flags, so a changed model or toolchain never reuses a stale library. `robot` names the
    robot in the cache's manifest (`optarm cache info`).

    Args:
        function: the CasADi function.
        robot: the robot's name in the cache's manifest (None: none).

    Returns:
        The compiled function (``casadi.external``), or `function` itself, with a
        `CacheWarning`, when the library does not load even rebuilt.

    Raises:
        CompilerError: no compiler, or the compilation failed.
    """
    name = function.name()
    key = cache_key(function.serialize(), ca.__version__, compiler(), *FLAGS)
    directory = store.entry(name, key)
    library = directory / f"{name}.so"
    for _ in range(2):   # a library that verifies but does not load is rebuilt once
        store.ensure(library, lambda: build_library([function], name, directory),
                     function=name, **({"robot": robot} if robot else {}))
        seen = store.digest(library)
        try:
            return ca.external(name, str(library))
        except RuntimeError as error:
            store.invalidate(library, seen)
            reason = str(error).strip().splitlines()[-1]
    warnings.warn(f"optarm: the compiled {library} does not load ({reason}); {name} runs in "
                  "CasADi's virtual machine instead.", CacheWarning, stacklevel=2)
    return function


def cached_library(functions: list[ca.Function], name: str, source: str = "",
                   header: str = "", flags: tuple[str, ...] = FLAGS,
                   label: str | None = None,
                   companions: tuple[tuple[str, str], ...] = (),
                   replaces: bool = False) -> Path:
    """The shared library of `functions` and extra C `source`, built once and cached on disk.

    Keyed like `jit` (the serialized functions, the extra source and `companions` (see
    `build_library`), CasADi, compiler, flags). `flags` replace `FLAGS` (e.g. a lower
    optimisation level for very large derivatives); `label` names the library in the cache's
    manifest and in the slow-build notice.

    Args:
        functions: the CasADi functions to compile.
        name: the library's name (a C identifier).
        source: extra C appended to the .c file.
        header: extra declarations appended to the .h file.
        flags: the compiler's flags.
        label: the library's name in the manifest and the notice (default `name`).
        companions: more C files, (file name, text), compiled into the library.
        replaces: `name` names one structure (a digest of it): its older entries are
            replaced (`optarm.compile.store.entry`).

    Returns:
        The path of the cached ``name.so`` (in its entry of `cache_dir()`).

    Raises:
        CompilerError: no compiler, or the compilation failed.
    """
    key = _library_key(functions, source, header, flags, companions)
    library, _ = stored_library(functions, name, store.entry(name, key, replaces), source,
                                header, flags, label, companions)
    return library


def _library_key(functions: list[ca.Function], source: str, header: str,
                 flags: tuple[str, ...], companions: tuple[tuple[str, str], ...]) -> str:
    return cache_key(*(f.serialize() for f in functions), source, header,
                     *(part for companion in companions for part in companion), ca.__version__,
                     compiler(), *flags)


def library_in_store(functions: list[ca.Function], name: str,
                     flags: tuple[str, ...] = FLAGS) -> Path | None:
    """The library `cached_library(functions, name, flags=flags)` returns, if it is built.

    Nothing is built: a caller that finds nothing can go on in CasADi's virtual machine and
    build in the background.

    Args:
        functions: the CasADi functions.
        name: the library's name.
        flags: the compiler's flags.

    Returns:
        The verified library's path, or None when it is not in the store (or does not verify).
    """
    key = _library_key(functions, "", "", flags, ())
    library = store.entry(name, key) / f"{name}.so"
    return library if store.verified(library) else None


def stored_library(functions: list[ca.Function], name: str, directory: Path, source: str = "",
                   header: str = "", flags: tuple[str, ...] = FLAGS, label: str | None = None,
                   companions: tuple[tuple[str, str], ...] = ()) -> tuple[Path, bool]:
    """`directory`/`name`.so, built once, verified and loadable: (its path, whether it was there).

    Built under the store's lock, with its manifest; loadable means with the functions'
    symbols. A library that verifies but does not load (garbage, or a foreign library without the
    symbols) is rebuilt once.

    Args:
        functions: the CasADi functions to compile (their symbols must load).
        name: the library's name (a C identifier).
        directory: the library's folder (made private).
        source: extra C appended to the .c file.
        header: extra declarations appended to the .h file.
        flags: the compiler's flags.
        label: the library's name in the manifest (default `name`).
        companions: more C files, (file name, text), compiled into the library.

    Returns:
        (the library's path, whether a verified library was already there).

    Raises:
        CompilerError: no compiler, a failed compilation, or a rebuilt library that still does
            not load.
    """
    directory = store.private_directory(directory)
    library = directory / f"{name}.so"
    reused = store.verified(library)
    symbols = tuple(f.name() for f in functions)
    for _ in range(2):
        store.ensure(library, lambda: build_library(functions, name, directory, flags=flags,
                                                    source=source, header=header,
                                                    companions=companions),
                     function=label or name)
        seen = store.digest(library)
        reason = store.loads(library, symbols)
        if reason is None:
            return library, reused
        store.invalidate(library, seen)   # (rebuilt by the next ensure)
        reused = False
    raise CompilerError(f"The compiled {library} does not load ({reason}), even rebuilt.")
