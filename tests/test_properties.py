"""Property-based tests: hostile inputs give a result or an OptarmError, nothing else.

Deterministic (hypothesis derandomized, bounded examples) so that CI stays fast. The inputs
(`fuzzing`): shipped problem and study files with one value replaced by one a careless or
hostile user writes (huge or negative integers, NaN and infinities, tiny numbers, strings where
numbers go, lists of the wrong length or depth, a key removed); the shipped ur4 URDF with one
attribute, element or joint end changed; `ik.solve`, composed IK (tasks, weights, tolerances
and constraints on the ur4, the UR5 and the Panda), the trajectory and simulation entry points,
the `Robot` methods, `CollisionModel`, `ik.VelocityController`, `ik.solve_batch` and
`codegen.generate` with such arguments; every refusal carries a message. What they return is
checked too (finite kinematics of a robot that loads, limits of a converged constrained IK,
finite simulation logs, ticks within their velocity limits). `benchmarks/fuzz_inputs.py` runs
the same targets with many more examples and counts what escapes.
"""

from __future__ import annotations

import tomllib
import warnings

import pytest
from fuzzing import PROBLEM_FILES, STUDY_FILES, TARGETS
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from optarm.errors import OptarmError

EXAMPLES = {"problem files": 80, "study files": 40, "URDF text": 80, "ik.solve": 100,
            "composed IK": 60, "trajectories and simulation": 100, "trajectory optimization": 60,
            "Robot methods": 80, "CollisionModel": 60,
            "VelocityController": 80, "solve_batch and codegen": 60}


@pytest.mark.parametrize("target", list(TARGETS))
def test_hostile_inputs_give_a_result_or_an_optarm_error(tmp_path, target):
    @settings(max_examples=EXAMPLES[target], derandomize=True, deadline=None,
              suppress_health_check=[HealthCheck.too_slow])
    @given(data=st.data())
    def run(data):
        def draw(options, label):
            return data.draw(st.sampled_from(list(options)), label=label)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                TARGETS[target](draw, tmp_path)
            except OptarmError as error:   # refused with optarm's own error, which says why
                message = str(error).strip()
                assert message and "Traceback" not in message, repr(error)
    run()


def test_the_mutations_cover_every_kind_and_every_study():
    kinds = {tomllib.loads(p.read_text())["problem"].get("kind", "ik") for p in PROBLEM_FILES}
    assert kinds == {"ik", "servo", "simulation", "trajectory", "trajopt", "retime"}, kinds
    assert len(PROBLEM_FILES) >= 40 and len(STUDY_FILES) >= 3
