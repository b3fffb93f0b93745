"""Compile machinery: CasADi functions to C, cached on disk, called with little overhead.

Depends on CasADi and NumPy only (and optarm's errors and validation). `cache` compiles and
caches shared libraries, `evaluator` calls a function through preallocated buffers, `native`
builds a CPython extension around generated C, `exports` is the table of functions
`optarm.codegen` can export, and `names` makes C identifiers.
"""

from optarm.compile.cache import (
    FLAGS,
    build_library,
    cache_dir,
    cache_key,
    compiler,
    fast,
    jit,
    jit_enabled,
)
from optarm.compile.evaluator import CheckedEvaluator, Evaluator, with_finite_flag
from optarm.compile.exports import EXPORTABLE, ExportTable, register_exportable
from optarm.compile.names import c_name, check_identifier
from optarm.compile.native import extension

__all__ = ["FLAGS", "build_library", "cache_dir", "cache_key", "compiler", "fast", "jit",
           "jit_enabled", "Evaluator", "CheckedEvaluator", "with_finite_flag", "EXPORTABLE",
           "ExportTable", "register_exportable", "c_name", "check_identifier", "extension"]
