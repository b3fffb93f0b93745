"""The on-disk store of compiled libraries: a private directory, checked manifests, locks.

Every library lives in its own entry directory under `root()` with a ``manifest.json`` that
records its SHA-256 (and what it is); a library is loaded only when its digest matches
(`verified`), else it is rebuilt (`ensure`). Directories are created with mode 0700; the root
is checked once (`optarm.compile.root`).
Builds of one entry are serialised by a lock file, so concurrent processes (study workers,
Dask) build it once and never load a half-written file.
"""

from __future__ import annotations

import contextlib
import ctypes
import fcntl
import hashlib
import json
import os
import re
import shutil
import stat
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

from optarm.compile.root import root, rooted
from optarm.errors import CompilerError

__all__ = ["root", "entry", "KEEP", "ensure", "verified", "record", "entries", "clear", "MANIFEST",
           "SLOW_BUILD", "private_directory", "remove", "loads", "invalidate", "digest",
           "is_entry", "rooted"]

MANIFEST = "manifest.json"
SLOW_BUILD = 2.0
"""A build longer than this [s] is announced with one line on stderr."""
BUILD_THREAD = "optarm-build"
"""The name of the thread of background builds (`optarm.compile.background`)."""


KEEP = 2
"""Entries of one structure kept at most (`entry` with ``replaces=True``): its newest ones."""
_SETTLED = 120.0
"""An entry this old [s] is no longer being built, and may be replaced."""


def entry(name: str, key: str, replaces: bool = False) -> Path:
    """The directory of one library (created 0700).

    What stands at its place and is not a directory of the user's (a symlink, a file, another
    user's directory) is removed first: the store never follows a link or writes elsewhere.

    Args:
        name: the library's name.
        key: its content key (`optarm.compile.cache.cache_key`).
        replaces: the name is that of one structure (it carries the structure's digest, as an
            IK solver's or a tick's does): its other entries are the same program built from
            another text (another compiler, CasADi or template), and only the `KEEP` newest
            stay, so that the store never piles up entries of one structure.
    """
    directory = private_directory(root() / f"{name}_{key}")
    if replaces:
        _replace_older(name, directory)
    return directory


def _replace_older(name: str, newest: Path) -> None:
    pattern = re.compile(re.escape(name) + r"_[0-9a-f]{20}")
    try:
        others = [d for d in root().iterdir() if d != newest and pattern.fullmatch(d.name)
                  and is_entry(d)]
        others.sort(key=lambda d: d.stat().st_mtime, reverse=True)
    except OSError:
        return
    now = time.time()
    for directory in others[KEEP - 1:]:
        with contextlib.suppress(OSError):
            if now - directory.stat().st_mtime > _SETTLED:
                remove(directory)


def private_directory(directory: Path) -> Path:
    """`directory`, a real directory of the user's (0700): anything else there is replaced.

    Raises:
        CompilerError: it cannot be made one (e.g. another user's folder that cannot be
            removed): nothing is built or loaded from a folder others control.
    """
    try:
        info = directory.lstat()
    except FileNotFoundError:
        info = None
    if info is not None and not (stat.S_ISDIR(info.st_mode) and info.st_uid == os.getuid()):
        remove(directory)
    try:
        directory.mkdir(mode=0o700, exist_ok=True)
        info = directory.lstat()
        if stat.S_ISDIR(info.st_mode) and info.st_uid == os.getuid():
            directory.chmod(0o700)
            info = directory.lstat()
    except OSError as error:
        raise CompilerError(f"Cannot use the cache entry {directory}: "
                            f"{error.strerror or error}.") from None
    if not (stat.S_ISDIR(info.st_mode) and info.st_uid == os.getuid()
            and not info.st_mode & (stat.S_IWGRP | stat.S_IWOTH)):
        raise CompilerError(f"The cache entry {directory} is not a private directory of this "
                            "user and cannot be replaced.")
    return directory


def remove(path: Path) -> None:
    """Remove `path`, whatever it is (a file, a link itself, a tree; never across a mount)."""
    try:
        if path.is_symlink() or not path.is_dir():
            path.unlink(missing_ok=True)
        elif not os.path.ismount(path):
            shutil.rmtree(path, ignore_errors=True)
    except OSError:
        pass


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def record(library: Path, **about: str) -> None:
    """Write the manifest of a freshly built `library` (atomically)."""
    manifest = {"library": library.name, "sha256": _digest(library), "built": time.time(),
                **about}
    fd, tmp = tempfile.mkstemp(dir=library.parent, suffix=".json")
    with os.fdopen(fd, "w") as out:
        json.dump(manifest, out)
    target = library.parent / MANIFEST
    if target.is_symlink() or target.is_dir():
        remove(target)
    os.replace(tmp, target)


def _manifest(directory: Path) -> dict:
    """The manifest of an entry, {} when it is missing, unreadable or not a JSON object."""
    path = directory / MANIFEST
    try:
        if path.is_symlink() or not path.is_file():
            return {}
        manifest = json.loads(path.read_text())
    except (OSError, ValueError, RecursionError):
        return {}
    return manifest if isinstance(manifest, dict) else {}


def verified(library: Path) -> bool:
    """Whether `library` exists, is the user's, and matches its manifest's SHA-256."""
    manifest = _manifest(library.parent)
    try:
        info = library.lstat()
        return (stat.S_ISREG(info.st_mode) and manifest.get("library") == library.name
                and info.st_uid == os.getuid()
                and not info.st_mode & (stat.S_IWGRP | stat.S_IWOTH)
                and manifest.get("sha256") == _digest(library))
    except OSError:
        return False


def _open_lock(path: Path) -> int:
    """The lock file's descriptor, a regular file; anything else there is replaced.

    Opened without following a link and without blocking (a FIFO would block an open for
    writing).
    """
    flags = os.O_WRONLY | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK
    for attempt in range(2):
        try:
            fd = os.open(path, flags | (os.O_EXCL if attempt else 0), 0o600)
        except OSError:
            remove(path)
            continue
        if stat.S_ISREG(os.fstat(fd).st_mode):
            os.set_blocking(fd, True)
            return fd
        os.close(fd)
        remove(path)
    raise CompilerError(f"Cannot make the lock file {path} a regular file.")


@contextlib.contextmanager
def _locked(directory: Path):
    fd = _open_lock(directory / ".lock")
    with os.fdopen(fd, "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def _notice(text: str) -> None:
    """One line on stderr (the stream of the moment; a closed one is skipped)."""
    try:
        print(text, file=sys.stderr, flush=True)
    except (ValueError, OSError):
        pass


@contextlib.contextmanager
def slow_notice(text: str, after: float | None = None):
    """One line `text` on stderr if the block takes longer than `after` [s] (none otherwise).

    Args:
        text: the line.
        after: the delay [s] before it is printed (None: `SLOW_BUILD` as it is at the call).

    Yields:
        Nothing; the notice is cancelled when the block ends.
    """
    notice = threading.Timer(SLOW_BUILD if after is None else after, _notice, (text,))
    notice.daemon = True
    notice.start()
    try:
        yield
    finally:
        notice.cancel()


def ensure(library: Path, build: Callable[[], None], **about: str) -> Path:
    """`library`, verified; built (once, under a lock) when missing, tampered or corrupt.

    Raises:
        CompilerError: the build failed, or its result does not verify.
    """
    if verified(library):
        return library
    with _locked(library.parent):
        if not verified(library):   # another process may have built it meanwhile
            if library.is_symlink() or library.is_dir():   # (a file is replaced atomically)
                remove(library)
            what = about.get("function", library.stem)
            where = library.parent.parent
            text = (f"optarm: compiling {what} in the background (cached in {where}); "
                    "interpreted until then" if threading.current_thread().name == BUILD_THREAD
                    else f"optarm: compiling {what} once (cached in {where})...")
            with slow_notice(text):
                build()
            if not library.exists():
                raise CompilerError(f"Building {library} produced no library.")
            library.chmod(0o700)   # whatever the umask gave the linker's output
            record(library, **about)
    if not verified(library):
        raise CompilerError(f"The library {library} does not match its manifest after a build.")
    return library


def entries() -> list[dict]:
    """The cached libraries: directory, size [bytes] and what the manifest says."""
    out = []
    try:
        found = sorted(root().iterdir())
    except OSError:
        return out
    for directory in found:
        if not is_entry(directory):
            continue
        size = 0
        with contextlib.suppress(OSError):
            size = sum(f.lstat().st_size for f in directory.rglob("*")
                       if not f.is_symlink() and f.is_file())
        out.append({**{k: v for k, v in _manifest(directory).items() if isinstance(k, str)},
                    "entry": directory.name, "size": size})
    return out


_ENTRY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*_[0-9a-f]{20}")
"""The name of an entry: the library's name, then 20 hex digits of its key."""


def is_entry(directory: Path) -> bool:
    """Whether `directory` is one of the store's entries (by its name and its contents).

    The store never touches anything else under its root.
    """
    if not _ENTRY.fullmatch(directory.name) or directory.is_symlink() or not directory.is_dir():
        return False
    try:
        return any(p.name in (MANIFEST, ".lock") or p.suffix in (".so", ".c", ".h")
                   for p in directory.iterdir())
    except OSError:
        return False


def clear() -> tuple[int, int]:
    """Remove every cached library: (entries removed, bytes freed); nothing else is touched."""
    count = freed = 0
    for item in entries():
        freed += item["size"]
        remove(root() / item["entry"])
        count += 1
    return count, freed


def invalidate(library: Path, seen: str | None = None) -> None:
    """Mark `library` for a rebuild: its manifest removed, under the entry's lock.

    Unless the file changed since it was found bad (`seen`, its SHA-256): another process
    rebuilt it meanwhile.
    """
    with _locked(library.parent):
        try:
            if seen is not None and _digest(library) != seen:
                return
        except OSError:
            pass
        remove(library.parent / MANIFEST)


def digest(library: Path) -> str | None:
    """The SHA-256 of `library`, None when it cannot be read."""
    try:
        return _digest(library)
    except OSError:
        return None


def loads(library: Path, symbols: tuple[str, ...] = ()) -> str | None:
    """Why `library` does not load as a shared library with `symbols` (None: it does).

    Opened and closed again with the C library's dlopen (a process that keeps a library open
    keeps its first copy, so a probe must not).

    Args:
        library: the shared library.
        symbols: names it must define.

    Returns:
        None, or the reason (the loader's message, or the first missing symbol).
    """
    handle = _DL.dlopen(str(library).encode(), _RTLD_NOW | _RTLD_LOCAL)
    if not handle:
        reason = _DL.dlerror()
        return reason.decode(errors="replace").strip() if reason else "it does not load"
    try:
        missing = [s for s in symbols if not _DL.dlsym(handle, s.encode())]
    finally:
        _DL.dlclose(handle)
    return f"it has no symbol {missing[0]}" if missing else None


_RTLD_NOW, _RTLD_LOCAL = 2, 0
_DL = ctypes.CDLL(None)   # (dlopen, dlsym and dlclose are the C library's: glibc 2.34+)
_DL.dlopen.restype, _DL.dlopen.argtypes = ctypes.c_void_p, [ctypes.c_char_p, ctypes.c_int]
_DL.dlsym.restype, _DL.dlsym.argtypes = ctypes.c_void_p, [ctypes.c_void_p, ctypes.c_char_p]
_DL.dlclose.argtypes = [ctypes.c_void_p]
_DL.dlerror.restype = ctypes.c_char_p
