"""Where the store of compiled libraries lives: its root directory, checked once.

$OPTARM_CACHE_DIR, else ~/.cache/optarm (XDG_CACHE_HOME). A root that is not owned by the
user, is writable by others, or cannot be used at all (a file, /proc, a read-only disk) is
replaced by a private temporary directory, with one `CacheWarning`. A background build resolves
the root its submitter had (`rooted`).
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import os
import shutil
import stat
import tempfile
import threading
import warnings
from pathlib import Path

from optarm.errors import CacheWarning

__all__ = ["root", "rooted"]


def _configured() -> Path:
    return Path(os.environ.get("OPTARM_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "optarm"))


def _problem(path: Path) -> str | None:
    """Why `path` cannot be the cache root, or None."""
    try:
        path.mkdir(mode=0o700, parents=True, exist_ok=True)
        info = path.stat()
    except OSError as error:
        return f"it cannot be created ({error.strerror or error})"
    if not stat.S_ISDIR(info.st_mode):
        return "it is not a directory"
    if info.st_uid != os.getuid():
        return "it belongs to another user"
    if info.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return "others can write to it"
    if not os.access(path, os.W_OK | os.X_OK):
        return "it is not writable"
    return None


@functools.lru_cache(maxsize=8)
def _root(configured: str) -> Path:
    path = Path(configured)
    reason = _problem(path)
    if reason is None:
        return path
    private = Path(tempfile.mkdtemp(prefix="optarm-cache-"))
    atexit.register(shutil.rmtree, private, ignore_errors=True)
    warnings.warn(f"optarm: not using the compile cache {path}: {reason}; using the private "
                  f"directory {private} for this process (set OPTARM_CACHE_DIR).", CacheWarning,
                  stacklevel=3)
    return private


_pinned = threading.local()


def root() -> Path:
    """The cache root: $OPTARM_CACHE_DIR, else ~/.cache/optarm (or a private temporary one).

    Inside `rooted` (a background build), the root that build was submitted under.
    """
    pinned = getattr(_pinned, "root", None)
    return pinned if pinned is not None else _root(str(_configured()))


@contextlib.contextmanager
def rooted(path: Path):
    """Resolve `root()` to `path` in this thread while the block runs.

    A build submitted to the background thread runs under the root of its submitter: the
    environment may have changed by the time it runs (a test's private cache, a study that
    moved its store), and the library must land where its caller will look.
    """
    before = getattr(_pinned, "root", None)
    _pinned.root = path
    try:
        yield path
    finally:
        _pinned.root = before
