"""Libraries of functions derived from one function, keyed by that function alone.

A trajectory stage's derivatives (its rows' Jacobian, its Lagrangian's gradient and Hessian)
take longer to build and to serialize than the compiled library takes to load: a Panda stage,
1.8 s a structure, where loading takes a millisecond. `DerivedLibrary` keys the library by the
stage function and the derivation's name, so a warm store is found without deriving anything.
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca

from optarm.compile import store
from optarm.compile.cache import FLAGS, cache_key, compiler, stored_library
from optarm.errors import CompilerError

__all__ = ["DerivedLibrary"]


class DerivedLibrary:
    """The library of functions derived from one function by a named recipe, keyed by it alone.

    The key hashes `function`'s serialization, the `recipe` (a name that changes whenever what
    `derive` builds changes), the derivation's qualified name, the derived functions' names,
    CasADi, the compiler and the flags: a warm store is found without building the derived
    functions (a trajectory stage's Hessians take longer to build and serialize than to load:
    Panda, 1.8 s a structure where loading takes a millisecond). On a miss, `prepare` derives
    them (in the caller's thread: CasADi's symbolic work is not thread-safe) and `load`
    compiles them.

    Args:
        function: the function the library derives from (its name names the library).
        recipe: the derivation's name and version.
        derive: function → the functions to compile, the first `function` itself.
        names: the derived functions' names, in `derive`'s order.
        flags: the compiler's flags.
    """

    def __init__(self, function: ca.Function, recipe: str,
                 derive: Callable[[ca.Function], list[ca.Function]], names: list[str],
                 flags: tuple[str, ...] = FLAGS):
        self.function, self.derive, self.names, self.flags = function, derive, names, flags
        self.name = function.name()
        key = cache_key(function.serialize(), recipe, derive.__module__, derive.__qualname__,
                        *names, ca.__version__, compiler(), *flags)
        self.directory = store.entry(self.name, key)
        self.library = self.directory / f"{self.name}.so"
        self._parts: list[ca.Function] | None = None

    @property
    def stored(self) -> bool:
        """Whether the library is built and verifies."""
        return store.verified(self.library)

    def prepare(self) -> None:
        """Derive the functions now when the library must be built (not in the store)."""
        if self._parts is None and not self.stored:
            self._parts = self.derive(self.function)

    def load(self, derive: bool = True) -> list[ca.Function]:
        """The derived functions, compiled (built first when not in the store).

        A library that verifies but does not load (another machine's, say) is rebuilt once.

        Args:
            derive: whether this call may derive the functions (False in a background thread:
                the caller derived them with `prepare`, or the build fails).

        Raises:
            CompilerError: the build failed, or it needed functions not derived (`derive`
                False), or the rebuilt library does not load either.
        """
        reason = ""
        for _ in range(2):
            if not self.stored:
                if self._parts is None and not derive:
                    raise CompilerError(f"{self.name}: the library left the store while it was "
                                        "being built; it is built in the next process.")
                self.prepare()
                stored_library(self._parts, self.name, self.directory, flags=self.flags)
            seen = store.digest(self.library)
            try:
                return [ca.external(name, str(self.library)) for name in self.names]
            except RuntimeError as error:
                store.invalidate(self.library, seen)
                reason = str(error).strip().splitlines()[-1]
        raise CompilerError(f"{self.library} does not load, rebuilt ({reason}).")
