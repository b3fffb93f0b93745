"""A low-overhead way to call a `casadi.Function` on NumPy arrays.

A plain ``f(numpy_array)`` call costs ~15 µs of conversion overhead, more than most robot
functions take to compute. `Evaluator` binds preallocated NumPy arrays to the function's
buffer once (`casadi.Function.buffer`), so one call is a copy in, an evaluation and a copy out.
An evaluator given an `upgrade` (a background build of the same function compiled) switches to
the compiled function at the first call after the build is done, keeping its arrays.
An `Evaluator` is not thread-safe: give each thread (or process) its own.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from optarm._validate import as_vector
from optarm.errors import InputError


class Evaluator:
    """Calls a dense-output `casadi.Function` through its buffer.

    Args:
        function: the CasADi function; every output must be dense.
        upgrade: a background build (`optarm.compile.background.Build`) whose result is the
            same function compiled (or None when it failed: the evaluator keeps `function`).

    Calling it with one array per input returns one array per output (a single array when the
    function has one output). Column vectors come back as 1-D arrays, matrices as 2-D arrays.
    `input` and `output` hold the same arrays by the function's input and output names
    (``ev.input["q"][:] = q``), so that callers never read them by position.
    """

    def __init__(self, function: ca.Function, upgrade=None):
        self.function = function
        self._in_storage: list[np.ndarray] = []
        self._out_storage: list[np.ndarray] = []
        self.inputs: list[np.ndarray] = []
        for i in range(function.n_in()):
            rows, cols = function.size_in(i)
            storage = np.zeros((cols, rows))
            self._in_storage.append(storage)
            self.inputs.append(storage.reshape(rows) if cols == 1 else storage.T)
        self.outputs: list[np.ndarray] = []
        for i in range(function.n_out()):
            if not function.sparsity_out(i).is_dense():
                raise ValueError(f"output {i} of {function.name()} must be dense")
            rows, cols = function.size_out(i)
            storage = np.zeros((cols, rows))
            self._out_storage.append(storage)
            self.outputs.append(storage.reshape(rows) if cols == 1 else storage.T)
        self.input = dict(zip(function.name_in(), self.inputs, strict=True))
        self.output = dict(zip(function.name_out(), self.outputs, strict=True))
        self._bind(function)
        self._single = function.n_out() == 1
        self._upgrade = upgrade
        self.evaluate = self._evaluate if upgrade is None else self._evaluate_until_upgraded
        """Evaluate on the current `inputs`, writing into `outputs` (no copies; hot loops)."""

    def _bind(self, function: ca.Function) -> None:
        buffer, evaluate = function.buffer()
        for i, storage in enumerate(self._in_storage):
            buffer.set_arg(i, memoryview(storage))
        for i, storage in enumerate(self._out_storage):
            buffer.set_res(i, memoryview(storage))
        self._buffer, self._evaluate = buffer, evaluate

    @property
    def compiled(self) -> bool:
        """Whether it evaluates compiled code (not CasADi's virtual machine)."""
        return self.function.class_name() == "External"

    def _evaluate_until_upgraded(self) -> None:
        upgrade = self._upgrade
        if upgrade is not None and upgrade.done():
            self._upgrade = None
            compiled = upgrade.result()
            if compiled is not None and compiled is not self.function:
                self._bind(compiled)
                self.function = compiled
            self.evaluate = self._evaluate
        self._evaluate()

    def __call__(self, *args: np.ndarray) -> np.ndarray | tuple[np.ndarray, ...]:
        """Copy `args` in, evaluate, return copies of the outputs."""
        for storage, value in zip(self.inputs, args, strict=True):
            storage[...] = value
        self.evaluate()
        if self._single:
            return self.outputs[0].copy()
        return tuple(out.copy() for out in self.outputs)


def with_finite_flag(function: ca.Function) -> ca.Function:
    """`function` with one more output, ``finite``: 1 when every input entry is finite, else 0.

    The check runs inside the (compiled) function, so validating inputs costs no NumPy call.

    Args:
        function: the CasADi function.

    Returns:
        ``<name>_checked``: the same inputs, the outputs of `function`, then ``finite``.
    """
    inputs = [ca.SX.sym(function.name_in(i), function.sparsity_in(i))
              for i in range(function.n_in())]
    outputs = function.call(inputs)
    entries = ca.vertcat(*[ca.vec(x) for x in inputs])
    finite = ca.mmin(ca.fabs(entries) < ca.inf)
    return ca.Function(f"{function.name()}_checked", inputs, [*outputs, finite],
                       [*function.name_in()], [*function.name_out(), "finite"])


class CheckedEvaluator(Evaluator):
    """An `Evaluator` of a `with_finite_flag` function whose inputs are all vectors.

    Calls validate cheaply: a NumPy float array of the right shape goes straight into the
    buffer; anything else, or a non-finite entry (flagged by the function itself), goes through
    `as_vector`, which raises the `InputError` that names the argument.
    """

    def __init__(self, function: ca.Function, where: str, upgrade=None):
        super().__init__(function, upgrade)
        self.where = where
        self.names = function.name_in()
        self._sizes = [function.size1_in(i) for i in range(function.n_in())]
        self._flag = self.outputs[-1]
        self._results = self.outputs[:-1]
        self._single = len(self._results) == 1

        self._shapes = [(size,) for size in self._sizes]
        self.fast = self._call1 if function.n_in() == 1 and self._single else self.__call__
        """The fastest way to call it: `_call1` for one input and one output (no loops)."""

    def _invalid(self, args) -> InputError:
        for size, name, value in zip(self._sizes, self.names, args, strict=True):
            as_vector(name, value, size, self.where)
        return InputError(f"The arguments of {self.where} must be finite.")

    def _call1(self, value):
        if type(value) is not np.ndarray or value.shape != self._shapes[0]:
            value = as_vector(self.names[0], value, self._sizes[0], self.where)
        self.inputs[0][...] = value
        self.evaluate()
        if self._flag[0] != 1.0:
            raise self._invalid((value,))
        return self._results[0].copy()

    def __call__(self, *args):
        """Evaluate with checked arguments (the `InputError` names a bad one)."""
        if len(args) != len(self.inputs):
            raise TypeError(f"{self.where} takes {len(self.inputs)} arguments")
        for storage, shape, name, value in zip(self.inputs, self._shapes, self.names, args,
                                                      strict=True):
            if type(value) is not np.ndarray or value.shape != shape:
                value = as_vector(name, value, shape[0], self.where)
            storage[...] = value
        self.evaluate()
        if self._flag[0] != 1.0:
            raise self._invalid(args)
        if self._single:
            return self._results[0].copy()
        return tuple(out.copy() for out in self._results)
