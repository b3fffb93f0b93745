"""Python extension modules around generated C: a call at C speed, its inputs checked in C.

`extension(f)` compiles CasADi's C code of `f` together with a small CPython wrapper
(``METH_FASTCALL``) that takes NumPy float64 vectors of the right lengths, checks that every
entry is finite, calls the function, and returns new NumPy arrays. Anything else (a list, the
wrong shape, a NaN) makes it return ``NotImplemented``, so that the caller's validating path
answers (and raises the `InputError` that names the argument). Built once per function and
cached on disk like `cache.jit`; None when no compiler or Python headers are available.
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import os
import sysconfig
import tempfile
from collections.abc import Callable
from pathlib import Path

import casadi as ca
import numpy as np

from optarm.compile import store
from optarm.compile.background import (
    HOT_CALLS,
    in_background,
    mode,
    run_compiler,
    sized_flags,
    submit,
)
from optarm.compile.cache import FLAGS, cache_key, compiler, jit_enabled
from optarm.errors import CompilerError

__all__ = ["extension", "extension_possible", "extension_cached", "fast_call", "with_native",
           "python_flags", "load_module"]

_TEMPLATE = r"""
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#include <numpy/arrayobject.h>
#include <math.h>
#include "{source}"

static const Py_ssize_t in_sizes[{n_in}] = {{{in_sizes}}};
static const npy_intp out_rows[{n_out}] = {{{out_rows}}};
static const npy_intp out_cols[{n_out}] = {{{out_cols}}};

static PyObject *call(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {{
  const casadi_real *arg[{sz_arg}];
  casadi_real *res[{sz_res}];
  casadi_int iw[{sz_iw} + 1];
  casadi_real w[{sz_w} + 1];
  PyObject *outs[{n_out}];
  if (nargs != {n_in}) Py_RETURN_NOTIMPLEMENTED;
  for (Py_ssize_t i = 0; i < {n_in}; ++i) {{
    PyObject *o = args[i];
    if (!PyArray_Check(o)) Py_RETURN_NOTIMPLEMENTED;
    PyArrayObject *a = (PyArrayObject *)o;
    if (PyArray_TYPE(a) != NPY_DOUBLE || PyArray_NDIM(a) != 1 ||
        PyArray_DIM(a, 0) != in_sizes[i] || !PyArray_IS_C_CONTIGUOUS(a) ||
        !PyArray_ISNOTSWAPPED(a) || !PyArray_ISALIGNED(a))
      Py_RETURN_NOTIMPLEMENTED;  /* the validating path converts (or names what is wrong) */
    const double *x = (const double *)PyArray_DATA(a);
    for (Py_ssize_t k = 0; k < in_sizes[i]; ++k)
      if (!isfinite(x[k])) Py_RETURN_NOTIMPLEMENTED;
    arg[i] = x;
  }}
  for (int j = 0; j < {n_out}; ++j) {{
    PyObject *out;
    if (out_cols[j] == 1) {{
      out = PyArray_SimpleNew(1, (npy_intp *)&out_rows[j], NPY_DOUBLE);
    }} else {{
      npy_intp dims[2] = {{out_rows[j], out_cols[j]}};
      out = PyArray_New(&PyArray_Type, 2, dims, NPY_DOUBLE, NULL, NULL, 0,
                        NPY_ARRAY_F_CONTIGUOUS, NULL);
    }}
    if (out == NULL) {{
      for (int k = 0; k < j; ++k) Py_DECREF(outs[k]);
      return NULL;
    }}
    outs[j] = out;
    res[j] = (casadi_real *)PyArray_DATA((PyArrayObject *)out);
  }}
  if ({name}(arg, res, iw, w, 0)) {{
    for (int k = 0; k < {n_out}; ++k) Py_DECREF(outs[k]);
    Py_RETURN_NOTIMPLEMENTED;
  }}
  if ({n_out} == 1) return outs[0];
  PyObject *tuple = PyTuple_New({n_out});
  for (int k = 0; k < {n_out}; ++k) PyTuple_SET_ITEM(tuple, k, outs[k]);
  return tuple;
}}

static PyMethodDef methods[] = {{
  {{"call", (PyCFunction)(void (*)(void))call, METH_FASTCALL, "Evaluate {name}."}},
  {{NULL, NULL, 0, NULL}}
}};

static struct PyModuleDef module = {{PyModuleDef_HEAD_INIT, "{module}", NULL, -1, methods}};

PyMODINIT_FUNC PyInit_{module}(void) {{
  import_array();
  return PyModule_Create(&module);
}}
"""

_FAILED: set[str] = set()


def _supported(f: ca.Function) -> bool:
    return all(f.size2_in(i) == 1 for i in range(f.n_in())) and all(
        f.sparsity_out(i).is_dense() for i in range(f.n_out()))


def extension_possible(function: ca.Function) -> bool:
    """Whether `extension` can try to build `function` here (compiler, Python headers)."""
    include = sysconfig.get_paths()["include"]
    return (jit_enabled() and _supported(function)
            and os.path.exists(os.path.join(include, "Python.h")))


def _location(function: ca.Function) -> tuple[str, str, Path]:
    """The cache key, module name and library path of `function`'s extension."""
    key = cache_key(function.serialize(), ca.__version__, compiler(), *FLAGS,
                    sysconfig.get_config_var("EXT_SUFFIX") or "", np.__version__, _TEMPLATE)
    module = f"_optarm_{function.name()}_{key}"
    return key, module, store.root() / f"_optarm_{function.name()}_{key}" / f"{module}.so"


def python_flags() -> tuple[str, ...] | None:
    """Compiler flags for a C file that is a Python extension module, or None.

    The include folders of Python and NumPy, and `FLAGS`; None where it cannot be built (no
    compiler, no Python.h).
    """
    include = sysconfig.get_paths()["include"]
    if not jit_enabled() or not os.path.exists(os.path.join(include, "Python.h")):
        return None
    return (*FLAGS, f"-I{include}", f"-I{np.get_include()}")


def load_module(library: Path, module: str):
    """The Python extension module `module` of a built library (None when it does not load)."""
    try:
        spec = importlib.util.spec_from_file_location(
            module, library, loader=importlib.machinery.ExtensionFileLoader(module, str(library)))
        loaded = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(loaded)
    except (ImportError, OSError):
        return None
    return loaded


def extension_cached(function: ca.Function) -> bool:
    """Whether `function`'s extension is in the cache already (loading it costs no build)."""
    return extension_possible(function) and store.verified(_location(function)[2])


def extension(function: ca.Function, robot: str | None = None):
    """The compiled ``call(*arrays)`` of `function`, or None where it cannot be built.

    `robot` names the robot in the cache's manifest (`optarm cache info`).

    Args:
        function: the CasADi function.
        robot: the robot's name in the cache's manifest (None: none).

    Returns:
        The compiled module's ``call``, or None (a function it cannot take, or a build or
        load that failed, which is not retried).
    """
    if not extension_possible(function):
        return None
    name = function.name()
    include = sysconfig.get_paths()["include"]
    key, module, library = _location(function)
    if key in _FAILED:
        return None
    try:
        directory = store.entry(f"_optarm_{name}", key)
        store.ensure(library, lambda: _build(function, module, directory, library, include),
                     function=f"{name} (Python call)", **({"robot": robot} if robot else {}))
        spec = importlib.util.spec_from_file_location(
            module, library, loader=importlib.machinery.ExtensionFileLoader(module, str(library)))
        loaded = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(loaded)
    except (CompilerError, ImportError, OSError):
        _FAILED.add(key)
        return None
    return loaded.call


def _build(f: ca.Function, module: str, directory: Path, library: Path, include: str) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    name = f.name()
    gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
    gen.add(f)
    gen.generate(str(directory) + os.sep)
    wrapper = directory / f"{module}.c"
    wrapper.write_text(_TEMPLATE.format(
        source=f"{name}.c", name=name, module=module, n_in=f.n_in(), n_out=f.n_out(),
        in_sizes=", ".join(str(f.size1_in(i)) for i in range(f.n_in())),
        out_rows=", ".join(str(f.size1_out(i)) for i in range(f.n_out())),
        out_cols=", ".join(str(f.size2_out(i)) for i in range(f.n_out())),
        sz_arg=max(f.sz_arg(), 1), sz_res=max(f.sz_res(), 1), sz_iw=f.sz_iw(), sz_w=f.sz_w()))
    fd, tmp = tempfile.mkstemp(suffix=".so", dir=directory)
    os.close(fd)
    flags = sized_flags(FLAGS, (directory / f"{name}.c").read_text())
    proc = run_compiler([compiler(), *flags, f"-I{include}", f"-I{np.get_include()}",
                         f"-I{directory}", str(wrapper), "-o", tmp, "-lm"])
    if proc.returncode != 0:
        os.unlink(tmp)
        raise CompilerError(proc.stderr.strip()[-2000:])
    os.replace(tmp, library)


def with_native(native: Callable | None, checked: Callable, n_in: int) -> Callable:
    """The extension call `native`, falling back to `checked` where it declines."""
    if native is None:
        return checked
    if n_in == 1:   # no argument tuple on the hot path of fk, jacobian, mass_matrix, ...
        def call1(q):
            out = native(q)
            return checked(q) if out is NotImplemented else out
        return call1
    if n_in == 2:
        def call2(x, y):
            out = native(x, y)
            return checked(x, y) if out is NotImplemented else out
        return call2

    def call(*args):
        out = native(*args)
        return checked(*args) if out is NotImplemented else out
    return call


def fast_call(function: ca.Function, checked: Callable, install: Callable[[Callable], None],
              robot: str | None = None) -> Callable:
    """The fastest call of `function`, with `checked` (validating) where the extension declines.

    With the extension cached (or ``OPTARM_JIT=sync``): that extension from the first call.
    Otherwise `checked` answers while the extension is built in the background, from the first
    call of a large function and from the `HOT_CALLS`-th call of a small one; when it is
    ready, the final call is handed to `install` (the caller's table) and used from then on.
    """
    if not extension_possible(function):
        return checked
    if mode() == "sync" or extension_cached(function):
        return with_native(extension(function, robot), checked, function.n_in())
    start_at = 1 if in_background([function]) else HOT_CALLS
    calls, build = 0, None

    def warming(*args):
        nonlocal calls, build
        if build is None:
            calls += 1
            if calls >= start_at:
                build = submit(("extension", *_location(function)[:2]),
                               f"{function.name()}{'' if robot is None else ' of ' + robot}"
                               " (Python call)",
                               lambda: extension(function, robot))
        elif build.done():
            ready = with_native(build.result(), checked, function.n_in())
            install(ready)
            return ready(*args)
        return checked(*args)
    return warming
