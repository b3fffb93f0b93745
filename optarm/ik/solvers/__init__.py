"""IK methods, one module each behind the `Method` interface, and their registry.

A new method joins by one module here and one entry below. `export` registers the C exports
(the ready-made problems and composed ones) with `optarm.codegen`'s tables.
"""

from optarm.ik.solvers import export as _export  # noqa: F401  (registers the C exports)
from optarm.ik.solvers.base import METHODS, Method, Prepared, get_method, register
from optarm.ik.solvers.gauss_newton import GaussNewton
from optarm.ik.solvers.nlp import NLP
from optarm.ik.solvers.qp import SequentialQP

for _method in (GaussNewton(), NLP(), SequentialQP()):
    register(_method)

__all__ = ["METHODS", "Method", "Prepared", "get_method", "register", "GaussNewton", "NLP",
           "SequentialQP"]
