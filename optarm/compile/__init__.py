"""Compile machinery: CasADi functions to C, cached on disk, called with little overhead.

Depends on CasADi and NumPy only (and optarm's errors and validation). `cache` compiles and
caches shared libraries (`store` keeps them, `background` builds the large ones while the
caller goes on), `evaluator` calls a function through preallocated buffers, `native`
builds a CPython extension around generated C, `exports` is the table of functions
`optarm.codegen` can export, and `names` makes C identifiers.
"""

from optarm.compile.background import wait_for_builds
from optarm.compile.cache import (
    C_PRELUDE,
    FLAGS,
    build_library,
    cache_dir,
    cache_key,
    cached_library,
    compiler,
    fast,
    fast_checked,
    fast_evaluator,
    jit,
    jit_enabled,
    library_in_store,
    stored_library,
    write_c,
)
from optarm.compile.derived import DerivedLibrary
from optarm.compile.evaluator import CheckedEvaluator, Evaluator, with_finite_flag
from optarm.compile.exports import (
    EXPORTABLE,
    PROBLEM_EXPORTS,
    SOURCE_EXPORTS,
    ExportTable,
    GeneratedSource,
    ProblemExport,
    SourceExport,
    functions_readme,
    problem_export,
    register_exportable,
    register_problem_export,
    register_source_export,
    renamed,
)
from optarm.compile.names import c_name, check_identifier
from optarm.compile.native import extension

__all__ = ["C_PRELUDE", "FLAGS", "build_library", "cached_library", "DerivedLibrary",
           "stored_library", "write_c",
           "library_in_store", "cache_dir",
           "cache_key", "compiler", "fast", "fast_evaluator", "fast_checked", "wait_for_builds",
           "jit", "jit_enabled", "Evaluator", "CheckedEvaluator", "with_finite_flag",
           "EXPORTABLE", "ExportTable", "register_exportable", "SOURCE_EXPORTS", "SourceExport",
           "GeneratedSource", "register_source_export", "ProblemExport", "PROBLEM_EXPORTS",
           "register_problem_export", "problem_export", "functions_readme", "renamed", "c_name",
           "check_identifier", "extension"]
