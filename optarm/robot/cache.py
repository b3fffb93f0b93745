"""What solvers build from a robot's symbolic model, built once per robot and reused.

A builder is a function ``build(robot, *args)`` decorated with `built_once`: its result is kept
in the robot's `BuildCache` under the builder itself and a key of its arguments, so every
builder has its own namespace (no ad-hoc key tuples shared between modules) and a step
function, an NLP or an evaluator is built once per robot, task kind and options, never in a
hot loop.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Hashable
from typing import Any, Protocol, TypeVar

__all__ = ["BuildCache", "built_once"]

T = TypeVar("T")


class BuildCache:
    """Objects built from one robot's model, by builder and key (not thread-safe)."""

    def __init__(self) -> None:
        self._entries: dict[tuple[Callable, Hashable], Any] = {}

    def get(self, builder: Callable, key: Hashable, build: Callable[[], T]) -> T:
        """The object of `builder` under `key`, made by ``build()`` on first use."""
        entry = (builder, key)
        if entry not in self._entries:
            self._entries[entry] = build()
        return self._entries[entry]

    def peek(self, builder: Callable, key: Hashable) -> Any:
        """The object of `builder` under `key` if it is built, else None (builds nothing).

        For a hot path's lookup: no closure made per call, as `built_once`'s wrapper makes
        one for `get`.
        """
        return self._entries.get((builder, key))

    def __len__(self) -> int:
        return len(self._entries)


class HasBuildCache(Protocol):
    """What `built_once` needs of a robot: its `BuildCache`."""

    build_cache: BuildCache


def built_once(key: Callable[..., Hashable] | None = None):
    """Decorate ``build(robot, *args)`` so that it runs once per robot and key.

    Args:
        key: ``key(robot, *args)`` -> the hashable that distinguishes results (default: the
            arguments after `robot`, which must then be hashable).
    """
    def decorate(build: Callable[..., T]) -> Callable[..., T]:
        @functools.wraps(build)
        def cached(robot: HasBuildCache, *args: Any) -> T:
            k = key(robot, *args) if key is not None else args
            return robot.build_cache.get(cached, k, lambda: build(robot, *args))
        return cached
    return decorate
