"""The IK methods' options (one frozen, validated object each) and the open method registry."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import cached_robot

import optarm
from optarm import ik
from optarm.ik.options import QP_RESTARTS, GaussNewtonOptions, IKOptions, NLPOptions, QPOptions
from optarm.ik.result import IKResult
from optarm.ik.solvers import METHODS, Method, register

TARGET = [-0.5, -0.2, 0.5, np.pi / 3]
Q0 = np.array([np.pi, -np.pi / 8, -np.pi / 6, 0.0])


def test_each_method_takes_its_own_options_and_refuses_the_others():
    robot = cached_robot("ur4")
    task = ik.PositionRoll(TARGET)
    for option, value in (("line_search", True), ("beta", 0.5), ("damping", 1e-6)):
        message = rf"\['{option}'\] of ik.solve do not apply to method 'nlp'"
        with pytest.raises(optarm.InputError, match=message):
            ik.solve(robot, task, Q0, method="nlp", **{option: value})
    for option, value in (("limits", (robot.lower, robot.upper)), ("restarts", 2),
                          ("seed", 1), ("solver", "box"), ("time_budget", 1.0)):
        with pytest.raises(optarm.InputError, match="do not apply to method 'gauss-newton'"):
            ik.solve(robot, task, Q0, **{option: value})
    inside = np.clip(Q0, robot.lower, robot.upper)
    assert ik.solve(robot, task, inside, method="qp", line_search=True, solver="box").converged


def test_options_are_frozen_validated_once_with_the_method_defaults():
    robot = cached_robot("ur4")
    options = QPOptions.from_keywords(robot, "ik.solve", line_search=True, max_iter=7)
    assert (options.line_search, options.max_iter) == (True, 7)
    assert options.damping == 1e-8 and options.restarts == QP_RESTARTS and options.seed == 0
    assert NLPOptions.from_keywords(robot, "ik.solve").restarts == ik.RESTARTS
    assert np.array_equal(options.lower, robot.lower) and np.array_equal(options.upper, robot.upper)
    with pytest.raises(dataclasses.FrozenInstanceError):
        options.max_iter = 3
    assert GaussNewtonOptions.keywords() == ["tol", "max_iter", "error_tol", "line_search",
                                             "damping", "beta", "posture"]
    assert "error_damping" in QPOptions.keywords()
    assert "limits" in NLPOptions.keywords() and "line_search" not in NLPOptions.keywords()


@pytest.mark.parametrize("option, value, message", [
    ("line_search", "yes", "'line_search' option of ik.solve must be True or False. Got 'yes'"),
    ("time_budget", -1.0, "'time_budget' option of ik.solve must be a float >= 0"),
    ("seed", -1, r"'seed' option of ik.solve must be an integer in \[0, "),
    ("solver", 3, "'solver' option of ik.solve must be a string"),
    ("error_tol", 0.0, "'error_tol' option of ik.solve must be a float > 0"),
    # Beyond the C solvers' integer types (a C int wrapped to a negative budget; a seed
    # beyond uint64 was silently truncated).
    ("max_iter", 10**18, r"'max_iter' option of ik.solve must be an integer in \[0, 2147483647\]"),
    ("restarts", 2**31, r"'restarts' option of ik.solve must be an integer in \[0, 2147483647\]"),
    ("seed", 2**64, r"'seed' option of ik.solve must be an integer in \[0, 18446744073709551615\]"),
])
def test_bad_option_values_are_named(option, value, message):
    with pytest.raises(optarm.InputError, match=message):
        ik.solve(cached_robot("ur4"), ik.PositionRoll(TARGET), Q0, method="qp",
                 **{option: value})


def test_a_new_method_joins_by_one_registration():
    @dataclasses.dataclass(frozen=True, kw_only=True)
    class StayOptions(IKOptions):
        method = "stay"

    class Stay(Method):
        """Returns the guess: enough to see `ik.solve` dispatch to it."""

        name = "stay"
        options_type = StayOptions

        def solve(self, robot, problem, parameters, q_init, options):
            return IKResult(q=q_init.copy(), converged=True, status="converged", iterations=0,
                            error=0.0, errors=np.zeros(1), gradients=np.zeros(1),
                            solve_time=0.0, method=self.name)

    register(Stay())
    try:
        res = ik.solve(cached_robot("ur4"), ik.PositionRoll(TARGET), Q0, method="stay",
                       max_iter=3)
        assert res.method == "stay" and np.array_equal(res.q, Q0)
        with pytest.raises(optarm.InputError, match="do not apply to method 'stay'"):
            ik.solve(cached_robot("ur4"), ik.PositionRoll(TARGET), Q0, method="stay",
                     line_search=True)
    finally:
        del METHODS["stay"]
    with pytest.raises(optarm.SolverNotFound, match="Unknown IK method 'stay'"):
        ik.solve(cached_robot("ur4"), ik.PositionRoll(TARGET), Q0, method="stay")


def test_task_is_an_abstract_base():
    with pytest.raises(TypeError, match="abstract"):
        ik.Task(np.zeros(3))

    class Half(ik.Task):
        def jacobian(self, model, target, error):
            return error

    with pytest.raises(TypeError, match="error"):
        Half(np.zeros(3))
