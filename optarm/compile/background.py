"""Builds that never keep a first call waiting: large functions compile in the background.

Compiling a function to C takes about a millisecond per scalar instruction at -O3 (a 60-joint
chain's mass matrix, 33 000 instructions: 31 s). The policy (``OPTARM_JIT``):

- unset or "1": a function with at most `SYNC_LIMIT` instructions is compiled before its first
  call (a fraction of a second, cached on disk); a larger one is served by CasADi's virtual
  machine at once while one background thread compiles it, and its evaluator switches to the
  compiled library as soon as the build is done (`Evaluator` checks at each call);
- "sync": every function is compiled before its first call (benchmarks that want the
  compiled speed from the first call);
- "0": nothing is compiled.

Builds run one at a time, in order, in a daemon thread (the compiler is a child process, so the
interpreter keeps running), except one whose result a caller asks for before that thread
reached it (`Build.result`): the caller builds it at once. A build still running when the
process exits is stopped and started again by the next process that needs it.
`wait_for_builds` waits for them.
"""

from __future__ import annotations

import atexit
import os
import queue
import subprocess
import threading
import time
import warnings
from collections.abc import Callable
from typing import Any

import casadi as ca

from optarm.compile import store
from optarm.compile.store import BUILD_THREAD
from optarm.errors import CacheWarning, InputError

__all__ = ["SYNC_LIMIT", "Build", "build_cost", "in_background", "submit", "wait_for_builds",
           "run_compiler", "sized_flags", "HUGE_SOURCE", "largest_function", "mode",
           "level_override", "LEVELS"]

SYNC_LIMIT = 4000
"""Functions with more scalar instructions than this compile in the background (default
mode): ~4 s at -O3 for one function in the worst case measured, usually much less."""


HOT_CALLS = 8
"""A small `Robot` call is compiled (in the background) from its this-many-th call on: one
that is called a few times only (a frame looked at once, a check) is never compiled."""


def mode() -> str:
    """The compile policy: "0" (off), "sync" or "1" (background for large functions)."""
    value = os.environ.get("OPTARM_JIT", "1")
    return value if value in ("0", "sync") else "1"


def build_cost(functions: list[ca.Function]) -> int:
    """Scalar instructions of `functions` and of the functions they call (a build's size)."""
    total = 0
    seen: set[str] = set()
    stack = list(functions)
    while stack:
        f = stack.pop()
        if f.name() in seen:
            continue
        seen.add(f.name())
        if f.is_a("SXFunction"):
            total += f.n_instructions()
        else:
            try:
                stack.extend(f.find_functions())
            except RuntimeError:   # a function CasADi cannot look into: count it as small
                pass
    return total


def in_background(functions: list[ca.Function]) -> bool:
    """Whether building `functions` goes to the background under the current policy."""
    return mode() == "1" and build_cost(functions) > SYNC_LIMIT


class Build:
    """One build in the background: `done()`, then `result()` (its value, or None if it failed).

    A failed build has warned once (`CacheWarning`, naming it and the reason); callers then go
    on with what they had (the interpreted path).
    """

    def __init__(self, label: str, work: Callable[[], Any]):
        self.label = label
        self._work = work
        self._root = store.root()   # where the submitter's libraries live (`store.rooted`)
        self._event = threading.Event()
        self._claimed = threading.Lock()   # held by whoever runs the work (once)
        self._value: Any = None
        self._error: str | None = None

    def run(self) -> None:
        """Do the work, unless another thread has taken it.

        (The build thread, or a caller that needed the value before the build thread reached
        it.)
        """
        if not self._claimed.acquire(blocking=False):
            return
        try:
            with store.rooted(self._root):
                self._value = self._work()
        except Exception as error:   # recorded and warned: the build thread must not die
            self._error = str(error).strip().splitlines()[-1] if str(error).strip() else \
                type(error).__name__
        finally:
            self._event.set()

    def done(self) -> bool:
        """Whether the build has finished (successfully or not)."""
        return self._event.is_set()

    def wait(self, timeout: float | None = None) -> bool:
        """Wait until it has finished; False on timeout."""
        return self._event.wait(timeout)

    def result(self) -> Any:
        """The build's value once done (None when it failed; it then warned once).

        A build the build thread has not started yet runs at once in the calling thread: what
        a caller needs now does not queue behind builds nobody waits for.
        """
        self.run()
        self._event.wait()
        if self._error is not None:
            error, self._error = self._error, None
            warnings.warn(f"optarm: the background build of {self.label} failed ({error}); "
                          "it keeps running in CasADi's virtual machine.", CacheWarning,
                          stacklevel=3)
        return self._value


_queue: queue.Queue[Build] = queue.Queue()
_builds: dict[object, Build] = {}
_lock = threading.Lock()
_worker: threading.Thread | None = None
_children: set[subprocess.Popen] = set()


def _serve() -> None:
    while True:
        build = _queue.get()
        build.run()
        _queue.task_done()


def submit(key: object, label: str, work: Callable[[], Any]) -> Build:
    """The background build of `key` (submitted once per process; later calls share it)."""
    global _worker
    key = (store.root(), key)   # (a build lands in the store it was submitted under)
    with _lock:
        build = _builds.get(key)
        if build is None:
            build = _builds[key] = Build(label, work)
            if _worker is None:
                _worker = threading.Thread(target=_serve, name=BUILD_THREAD, daemon=True)
                _worker.start()
            _queue.put(build)
    return build


def wait_for_builds(timeout: float | None = None, matching: str | None = None) -> bool:
    """Wait for the background builds submitted so far; False if `timeout` [s] ran out.

    A build the build thread has not started yet is built by the caller at once (waiting for
    it is needing it), so two compilers run; `timeout` bounds the waits for builds under way.

    Args:
        timeout: the longest wait over all builds [s] (None: no limit).
        matching: only the builds whose label contains this text (None: every build).

    Returns:
        True when every build waited for is done, False when the timeout ran out first.
    """
    with _lock:
        pending = [b for b in _builds.values() if matching is None or matching in b.label]
    deadline = None if timeout is None else time.monotonic() + timeout
    for build in pending:
        build.run()   # (returns at once when another thread has it)
        left = None if deadline is None else max(0.0, deadline - time.monotonic())
        if not build.wait(left):
            return False
    return True


HUGE_SOURCE = 1_000_000
"""Generated C with a function beyond this many bytes compiles at -O0 (`sized_flags`): GCC's
optimizers grow faster than linearly on one huge straight-line function. Measured on the
exported solver of a UR5 problem with 300 constraints (1.8 MB): -O0 8.4 s and 0.47 GB, -O1
198 s and 11.4 GB (-O3 more: the 14 GB of issue 32); with 100 (0.64 MB): -O0 2.3 s, -O1 and
-O3 14 s. Many functions of moderate size (a trajectory stage calling its distances' pieces:
1.6 MB, the largest 0.4 MB) keep their level: their time grows with their sum."""


def largest_function(text: str) -> int:
    """The bytes of the longest top-level function of C `text`.

    (Each ends in a "}" at column 0, as generated C's do.)
    """
    return max((len(part) for part in text.split("\n}\n")), default=0)


LEVELS = ("-O0", "-O1", "-O2", "-O3")
"""The optimization levels ``OPTARM_OPT`` may ask for."""


def level_override() -> str | None:
    """The optimization level ``OPTARM_OPT`` asks for every build (None: the builds' own).

    The test suite sets -O0: compiling is most of its time from a cold cache, and its checks
    are of numbers, not speed. `optarm.compile.cache.cache_key` keys builds by it, so they
    never stand in for the default ones.

    Raises:
        InputError: a value that is not one of `LEVELS`.
    """
    value = os.environ.get("OPTARM_OPT", "").strip()
    if not value:
        return None
    if value not in LEVELS:
        raise InputError(f"OPTARM_OPT must be one of {', '.join(LEVELS)} (or unset). Got "
                         f"{value!r}.")
    return value


def sized_flags(flags: tuple[str, ...], source: str) -> tuple[str, ...]:
    """`flags`, with -O0 when a function of the C text `source` exceeds `HUGE_SOURCE` bytes.

    Or the level ``OPTARM_OPT`` asks for, when lower (`level_override`).
    """
    levels = [f for f in flags if f in LEVELS]
    levels += ["-O0"] if largest_function(source) > HUGE_SOURCE else []
    override = level_override()
    levels += [] if override is None else [override]
    if not levels:
        return flags
    return tuple(min(levels) if f.startswith("-O") else f for f in flags)


def run_compiler(args: list[str]) -> subprocess.CompletedProcess:
    """Run the C compiler (no shell); stopped if the process exits while it runs."""
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    with _lock:
        _children.add(proc)
    try:
        stdout, stderr = proc.communicate()
    finally:
        with _lock:
            _children.discard(proc)
    return subprocess.CompletedProcess(args, proc.returncode, stdout, stderr)


@atexit.register
def _stop_children() -> None:
    with _lock:
        children = list(_children)
    for proc in children:
        proc.kill()
