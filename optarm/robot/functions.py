"""A robot's function table: its CasADi functions, their compiled evaluators and fast calls.

The `Robot` facade asks this table for "the fastest call of function `kind` at frame
`frame`": a compiled CPython extension around the generated C when it can be built (NumPy
float64 vectors of the right lengths with finite entries go straight to the C code), else the
validating evaluator (`CheckedEvaluator`), which converts other array-likes or raises the
`InputError` that names the argument. Everything is built once per function and frame.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import as_batch
from optarm.compile import (
    CheckedEvaluator,
    Evaluator,
    c_name,
    fast_checked,
    fast_evaluator,
    with_finite_flag,
)
from optarm.compile.native import extension_possible, fast_call
from optarm.errors import InputError
from optarm.symbolic import GRAVITY, Body, Frame, SymbolicModel, dynamics_functions

__all__ = ["FunctionTable", "KINEMATIC", "DYNAMIC", "MATRICES", "BATCH", "MODEL_FUNCTIONS"]

KINEMATIC = ("fk", "jacobian", "analytic_jacobian", "jdot_qdot")
"""Functions of a frame (default the ee frame)."""
DYNAMIC = ("rnea", "gravity", "mass_matrix", "coriolis", "forward_dynamics", "energy")
MATRICES = ("fk", "jacobian", "analytic_jacobian", "mass_matrix")
"""The functions whose output is a matrix, kept (rows, cols) even with one column (nv = 1)."""
"""Functions of the whole robot."""
MODEL_FUNCTIONS = (*KINEMATIC, *DYNAMIC)
"""Every function of `Robot.functions`, in export order."""
BATCH = 256
"""Calls per evaluation of the batched (mapped) functions."""

RNEA_DEFAULT = "rnea_default"
"""The common RNEA call: default gravity, no ee wrench (three inputs)."""


class FunctionTable:
    """The functions of one robot and the fastest way to call each.

    Args:
        model: the robot's symbolic model.
        bodies: the body of each joint.
        frame_of: resolves a frame name (None: the ee frame) to its `Frame`, raising
            `FrameNotFound` for unknown names.
        robot: the robot's name (recorded with its compiled libraries).

    Attributes:
        functions: {name: casadi.Function} of the ee frame's kinematics and of the dynamics.
    """

    def __init__(self, model: SymbolicModel, bodies: Sequence[Body],
                 frame_of: Callable[[str | None], Frame], robot: str | None = None):
        self.model = model
        self.robot = robot
        self.frame_of = frame_of
        self.ee = frame_of(None)
        self._frame_functions: dict[str, dict[str, ca.Function]] = {}
        self._checked: dict[tuple[str, str | None], CheckedEvaluator] = {}
        self._plain: dict[tuple[str, str | None], ca.Function] = {}
        self._calls: dict[tuple[str, str | None], Callable] = {}
        self._batch: dict[tuple[str, str | None], Evaluator] = {}
        self.functions: dict[str, ca.Function] = {
            **self.frame_functions(None),
            **dynamics_functions(model, list(bodies), self.ee),
        }

    def frame_functions(self, frame: str | None) -> dict[str, ca.Function]:
        """The kinematic functions of a frame (built once per frame).

        Returns:
            {"fk", "jacobian", "analytic_jacobian", "jdot_qdot"}; for frames other than the
            ee frame the function names carry the frame's name (``fk_<frame>``).
        """
        f = self.frame_of(frame)
        if f.name not in self._frame_functions:
            suffix = "" if f.name == self.ee.name else "_" + c_name(f.name)
            self._frame_functions[f.name] = self.model.frame_functions(f, suffix)
        return self._frame_functions[f.name]

    def function(self, kind: str, frame: str | None = None) -> ca.Function:
        """The plain CasADi function behind a call.

        A frame's kinematics, a dynamics function, or `RNEA_DEFAULT`.
        """
        key = (kind, frame)
        function = self._plain.get(key)
        if function is None:
            if kind in KINEMATIC:
                function = self.frame_functions(frame)[kind]
            elif kind == RNEA_DEFAULT:
                rnea = self.functions["rnea"]
                n = self.model.nq
                q, qd, qdd = (ca.SX.sym(name, n) for name in ("q", "qd", "qdd"))
                function = ca.Function(
                    RNEA_DEFAULT, [q, qd, qdd],
                    [rnea(q, qd, qdd, ca.DM(GRAVITY), ca.DM.zeros(6))],
                    ["q", "qd", "qdd"], ["tau"])
            else:
                function = self.functions[kind]
            self._plain[key] = function
        return function

    def checked(self, kind: str, frame: str | None = None) -> CheckedEvaluator:
        """The validating evaluator of a function.

        It is compiled only where no extension can be built (no Python headers): otherwise it
        serves only the calls the extension declines (lists, other dtypes, bad input), whose
        conversion costs more than CasADi's virtual machine does, so the robot's functions
        are compiled once each, not twice.
        """
        key = (kind, frame)
        evaluator = self._checked.get(key)
        if evaluator is None:
            plain = self.function(kind, frame)
            where = f"Robot.{kind.removesuffix('_default')}"
            evaluator = self._checked[key] = fast_checked(
                with_finite_flag(plain), where, compiled=not extension_possible(plain))
        return evaluator

    def call(self, kind: str, frame: str | None = None) -> Callable:
        """The fastest call of a function, looked up once per (function, frame).

        `optarm.compile.native.fast_call`: the extension from the first call when it is
        cached, else the validating evaluator until the extension, built in the background
        once the function is hot (or at once when large), takes over.
        """
        key = (kind, frame)
        call = self._calls.get(key)
        if call is None:
            call = self._calls[key] = fast_call(
                self.function(kind, frame), self.checked(kind, frame).fast,
                lambda ready: self._calls.__setitem__(key, ready), self.robot)
        return call

    def batch(self, name: str, args: Sequence[ArrayLike], frame: str | None = None) -> np.ndarray:
        """Evaluate one function over N inputs at once (see `Robot.batch`)."""
        kinematic = name in KINEMATIC
        if not kinematic and (name not in DYNAMIC or name == "energy"):
            raise InputError(f"Robot.batch cannot evaluate '{name}'.")
        where = f"Robot.batch('{name}')"
        ev = self._batch_evaluator(name, frame if kinematic else None)
        n_user = len(ev.function.name_in()) - (2 if name == "rnea" else 0)
        if len(args) != n_user:
            raise InputError(f"{where} takes {n_user} arrays "
                             f"({', '.join(ev.function.name_in()[:n_user])}). Got {len(args)}.")
        arrays = [as_batch(n, a, ev.inputs[i].shape[0], where)
                  for i, (n, a) in enumerate(zip(ev.function.name_in(), args, strict=False))]
        count = len(arrays[0])
        if any(len(a) != count for a in arrays):
            raise InputError(f"The arrays of {where} must have the same number of rows.")
        if name == "rnea":
            ev.inputs[3][...] = GRAVITY[:, None]
            ev.inputs[4][...] = 0.0
        rows, cols = ev.function.size_out(0)
        per_call = cols // BATCH
        out = np.empty((count, rows, per_call))
        for start in range(0, count, BATCH):
            chunk = [a[start:start + BATCH] for a in arrays]
            k = len(chunk[0])
            for storage, part in zip(ev.inputs, chunk, strict=False):  # rnea: 5 inputs, 3 given
                storage[:, :k] = part.T
                storage[:, k:] = part[-1:].T  # padding: repeat the last row
            ev.evaluate()
            out[start:start + k] = ev.outputs[0].reshape(rows, BATCH, per_call)[:, :k] \
                .transpose(1, 0, 2)
        return out[:, :, 0] if per_call == 1 and name not in MATRICES else out

    def _batch_evaluator(self, name: str, frame: str | None) -> Evaluator:
        key = (name, frame)
        if key not in self._batch:
            f = self.frame_functions(frame)[name] if name in KINEMATIC else self.functions[name]
            mapped = f.map(f"{f.name()}_batch{BATCH}", "serial", BATCH, [], [], {})
            self._batch[key] = fast_evaluator(mapped, robot=self.robot)
        return self._batch[key]
