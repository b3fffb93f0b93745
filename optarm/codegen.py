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
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from optarm.errors import CompilerError, InputError

__all__ = ["generate", "compile", "CompiledLibrary", "GeneratedCode", "EXPORTABLE", "jit", "fast",
           "jit_enabled", "cache_dir", "compiler", "FLAGS"]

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


def fast(function: ca.Function) -> ca.Function:
    """`jit(function)` when compiling is enabled (`jit_enabled`), else the function itself."""
    return jit(function) if jit_enabled() else function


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


# -- public API: generate / compile -------------------------------------------------------------

EXPORTABLE = ("fk", "jacobian", "analytic_jacobian", "jdot_qdot", "rnea", "gravity",
              "mass_matrix", "coriolis", "forward_dynamics", "energy", "ik_step_position",
              "ik_step_position_roll", "ik_step_pose", "simulation_step")
"""Function names `generate` and `compile` accept (each also as ``<name>_batch``)."""


def _function(robot, name: str) -> ca.Function:
    """A robot's exportable function by name (building it once if it is a solver step)."""
    if name in robot.functions:
        return robot.functions[name]
    if name.startswith("ik_step_"):
        from optarm import ik
        from optarm.ik.gauss_newton import step_function

        task = {"position": ik.Position(np.zeros(3)),
                "position_roll": ik.PositionRoll(np.zeros(4)),
                "pose": ik.Pose(np.eye(4))}[name.removeprefix("ik_step_")]
        return step_function(robot, task)
    if name == "simulation_step":
        from optarm.simulate import step_function

        return step_function(robot)
    raise InputError(f"Cannot export '{name}'. Exportable functions: {', '.join(EXPORTABLE)} "
                     "(each also as <name>_batch).")


def _renamed(f: ca.Function, name: str) -> ca.Function:
    inputs = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    return ca.Function(name, inputs, f.call(inputs), f.name_in(), f.name_out())


def export_functions(robot, functions: Sequence[str], prefix: str,
                     batch: int) -> list[ca.Function]:
    """The functions named `<prefix>_<name>`, batched ones mapped over `batch` inputs."""
    check_identifier("prefix", prefix)
    if isinstance(functions, str):
        functions = [functions]
    if not functions:
        raise InputError("Name at least one function to export.")
    out = []
    for name in functions:
        check_identifier("function name", name)
        base_name = name.removesuffix("_batch")
        f = _renamed(_function(robot, base_name), f"{prefix}_{base_name}")
        if name.endswith("_batch"):
            f = f.map(f"{prefix}_{name}", "serial", batch, [], [], {})
        out.append(f)
    return out


@dataclass(frozen=True)
class GeneratedCode:
    """What `generate` wrote."""

    source: Path
    header: Path
    readme: Path
    symbols: list[str]


def generate(robot, functions: Sequence[str] = ("rnea",), directory: str | os.PathLike = "out",
             prefix: str | None = None, batch: int = 1000) -> GeneratedCode:
    """Write C code of the robot's functions: ``<prefix>.c``, ``<prefix>.h`` and a README.

    The code is CasADi's standard C API (``<prefix>_<function>``, ``..._work``,
    ``..._incref``, ...) and compiles on its own (``cc -O3 -c <prefix>.c``), without CasADi.

    Args:
        robot: the `optarm.Robot`.
        functions: names of `EXPORTABLE`; ``<name>_batch`` maps the function over `batch`
            inputs stored side by side (column k of each input is call k).
        directory: where to write (created).
        prefix: C prefix; default the robot's name. Must be a C identifier.
        batch: number of calls of the batched variants.

    Raises:
        InputError: a prefix or function name that is not a C identifier or not exportable
            (before any file is written).
    """
    prefix = c_prefix(robot, prefix)
    exported = export_functions(robot, functions, prefix, batch)
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    gen = ca.CodeGenerator(f"{prefix}.c", {"with_header": True})
    for f in exported:
        gen.add(f)
    gen.generate(str(directory) + os.sep)
    readme = directory / "README.md"
    readme.write_text(_readme(robot, prefix, exported))
    return GeneratedCode(directory / f"{prefix}.c", directory / f"{prefix}.h", readme,
                         [f.name() for f in exported])


def c_prefix(robot, prefix: str | None) -> str:
    """The C prefix: the given one (checked), else the robot's name made an identifier."""
    if prefix is None:
        return re.sub(r"\W", "_", robot.name) if re.match(r"[A-Za-z_]", robot.name) else \
            "robot_" + re.sub(r"\W", "_", robot.name)
    return check_identifier("prefix", prefix)


def _readme(robot, prefix: str, functions: list[ca.Function]) -> str:
    rows = []
    for f in functions:
        ins = ", ".join(f"{f.name_in(i)} ({f.size1_in(i)}×{f.size2_in(i)})" for i in range(f.n_in()))
        outs = ", ".join(f"{f.name_out(i)} ({f.size1_out(i)}×{f.size2_out(i)})"
                         for i in range(f.n_out()))
        rows.append(f"| `{f.name()}` | {ins} | {outs} |")
    first = functions[0].name()
    return f"""# {prefix}: C code of the {robot.name} model, generated by optarm

`{prefix}.c` and `{prefix}.h` need no CasADi and no other library than libm:

    cc -O3 -c {prefix}.c

| function | inputs | outputs |
|---|---|---|
{chr(10).join(rows)}

Matrices are stored column by column (column-major), dense. Calling one function (CasADi's
standard C API):

```c
#include <stdlib.h>
#include "{prefix}.h"

casadi_int sz_arg, sz_res, sz_iw, sz_w;
{first}_work(&sz_arg, &sz_res, &sz_iw, &sz_w);   /* sizes of the work arrays */
const casadi_real **arg = malloc(sz_arg * sizeof *arg);
casadi_real **res = malloc(sz_res * sizeof *res);
casadi_int *iw = malloc((sz_iw + 1) * sizeof *iw);
casadi_real *w = malloc((sz_w + 1) * sizeof *w);
arg[0] = q;        /* inputs in the order of the table */
res[0] = out;      /* outputs likewise */
int status = {first}(arg, res, iw, w, 0);        /* 0 on success */
```

(`{first}_SZ_ARG`, `_SZ_RES`, `_SZ_IW`, `_SZ_W` give the same sizes at compile time.)
```

Joint order: {", ".join(robot.joint_names)}.
A `_batch` function takes its inputs side by side (column k is call k) and returns its outputs
the same way. See optarm's `examples/c/` for a complete program.
"""


class CompiledLibrary:
    """A shared library of the robot's functions, loaded with `casadi.external`.

    Methods mirror `Robot`'s numeric ones (``lib.fk(q)``, ``lib.rnea(q, qd, qdd)``, ...) for
    the functions it was built with; `call(name, *args)` calls any of them, batched ones too.

    Attributes:
        path: the shared library.
        functions: {name: casadi.Function} of the loaded functions (names without prefix).
        reused: True when an existing library from the cache was loaded.
    """

    def __init__(self, robot, path: Path, prefix: str, names: list[str], reused: bool):
        from optarm._evaluate import Evaluator

        self.robot = robot
        self.path = path
        self.prefix = prefix
        self.reused = reused
        self.functions = {name: ca.external(f"{prefix}_{name}", str(path)) for name in names}
        self._evaluators = {name: Evaluator(f) for name, f in self.functions.items()}

    def __repr__(self) -> str:
        return f"CompiledLibrary({str(self.path)!r}, functions={list(self.functions)})"

    def call(self, name: str, *args):
        """Evaluate function `name` on NumPy arrays (validated against its input sizes)."""
        from optarm._validate import as_array

        if name not in self._evaluators:
            raise InputError(f"This library has no function '{name}'. It has: "
                             f"{', '.join(self._evaluators)}.")
        ev = self._evaluators[name]
        where = f"CompiledLibrary.{name}"
        if len(args) != len(ev.inputs):
            raise InputError(f"{where} takes {len(ev.inputs)} inputs "
                             f"({', '.join(ev.function.name_in())}). Got {len(args)}.")
        checked = []
        for i, value in enumerate(args):
            array = as_array(ev.function.name_in(i), value, where)
            if array.size != ev.inputs[i].size:
                raise InputError(f"The '{ev.function.name_in(i)}' argument of {where} must have "
                                 f"shape {ev.inputs[i].shape}. Got shape {array.shape}.")
            checked.append(array.reshape(ev.inputs[i].shape))
        return ev(*checked)

    def fk(self, q):
        """`Robot.fk`, by the compiled library."""
        return self.call("fk", q)

    def jacobian(self, q):
        """`Robot.jacobian`, by the compiled library."""
        return self.call("jacobian", q)

    def analytic_jacobian(self, q):
        """`Robot.analytic_jacobian`, by the compiled library."""
        return self.call("analytic_jacobian", q)

    def jdot_qdot(self, q, qd):
        """`Robot.jdot_qdot`, by the compiled library."""
        return self.call("jdot_qdot", q, qd)

    def rnea(self, q, qd, qdd, gravity=None, f_ee=None):
        """`Robot.rnea`, by the compiled library."""
        from optarm.dynamics import GRAVITY

        return self.call("rnea", q, qd, qdd, GRAVITY if gravity is None else gravity,
                         np.zeros(6) if f_ee is None else f_ee)

    def gravity(self, q):
        """`Robot.gravity`, by the compiled library."""
        return self.call("gravity", q)

    def mass_matrix(self, q):
        """`Robot.mass_matrix`, by the compiled library."""
        return self.call("mass_matrix", q)

    def coriolis(self, q, qd):
        """`Robot.coriolis`, by the compiled library."""
        return self.call("coriolis", q, qd)

    def forward_dynamics(self, q, qd, tau):
        """`Robot.forward_dynamics`, by the compiled library."""
        return self.call("forward_dynamics", q, qd, tau)


def compile(robot, functions: Sequence[str] = ("fk", "jacobian", "rnea"),
            directory: str | os.PathLike | None = None, prefix: str | None = None,
            batch: int = 1000) -> CompiledLibrary:
    """Generate, compile (``$CC`` or cc, `FLAGS`) and load a library of the robot's functions.

    Libraries are cached by a hash of the functions (the model they come from), the flags, the
    compiler and the CasADi version: a second call with the same inputs loads the existing
    library.

    Args:
        robot: the `optarm.Robot`.
        functions: names of `EXPORTABLE` (``<name>_batch`` for batched variants).
        directory: where libraries are built and cached; default `cache_dir()`.
        prefix: C prefix (a C identifier); default the robot's name.
        batch: number of calls of the batched variants.

    Raises:
        InputError: bad names (before any file is written). CompilerError: no or failing compiler.
    """
    prefix = c_prefix(robot, prefix)
    exported = export_functions(robot, functions, prefix, batch)
    cc = compiler()
    key = _key(*(f.serialize() for f in exported), ca.__version__, cc, *FLAGS)
    folder = Path(directory) if directory is not None else cache_dir()
    build = folder / f"{prefix}_{key}"
    library = build / f"{prefix}.so"
    reused = library.exists()
    if not reused:
        build_library(exported, prefix, build)
    names = [f.name().removeprefix(prefix + "_") for f in exported]
    return CompiledLibrary(robot, library, prefix, names, reused)
