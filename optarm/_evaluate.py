"""A low-overhead way to call a `casadi.Function` on NumPy arrays.

A plain ``f(numpy_array)`` call costs ~15 µs of conversion overhead, more than most robot
functions take to compute. `Evaluator` binds preallocated NumPy arrays to the function's
buffer once (`casadi.Function.buffer`), so one call is a copy in, an evaluation and a copy out.
An `Evaluator` is not thread-safe: give each thread (or process) its own.
"""

from __future__ import annotations

import casadi as ca
import numpy as np


class Evaluator:
    """Calls a dense-output `casadi.Function` through its buffer.

    Args:
        function: the CasADi function; every output must be dense.

    Calling it with one array per input returns one array per output (a single array when the
    function has one output). Column vectors come back as 1-D arrays, matrices as 2-D arrays.
    """

    def __init__(self, function: ca.Function):
        self.function = function
        self._buffer, self._evaluate = function.buffer()
        self.inputs: list[np.ndarray] = []
        for i in range(function.n_in()):
            rows, cols = function.size_in(i)
            storage = np.zeros((cols, rows))
            self._buffer.set_arg(i, memoryview(storage))
            self.inputs.append(storage.reshape(rows) if cols == 1 else storage.T)
        self.outputs: list[np.ndarray] = []
        for i in range(function.n_out()):
            if not function.sparsity_out(i).is_dense():
                raise ValueError(f"output {i} of {function.name()} must be dense")
            rows, cols = function.size_out(i)
            storage = np.zeros((cols, rows))
            self._buffer.set_res(i, memoryview(storage))
            self.outputs.append(storage.reshape(rows) if cols == 1 else storage.T)
        self._single = function.n_out() == 1
        self.evaluate = self._evaluate
        """Evaluate on the current `inputs`, writing into `outputs` (no copies; hot loops)."""

    def __call__(self, *args: np.ndarray) -> np.ndarray | tuple[np.ndarray, ...]:
        for storage, value in zip(self.inputs, args, strict=True):
            storage[...] = value
        self._evaluate()
        if self._single:
            return self.outputs[0].copy()
        return tuple(out.copy() for out in self.outputs)
