"""Property-based tests: mutated problem files give a result or an OptarmError, nothing else.

Deterministic (hypothesis derandomized, bounded examples) so that CI stays fast. Each example
takes a shipped problem of the cheap kinds and replaces one value by one of the values a
careless or hostile user writes: huge or negative integers, NaN and infinities, tiny numbers,
strings where numbers go, lists of the wrong length or depth.
"""

from __future__ import annotations

import math
import tomllib
import warnings
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from optarm.errors import OptarmError
from optarm.experiments import load_problem, run_problem

PROBLEMS = Path(__file__).parents[1] / "problems"
FILES = sorted(p for p in PROBLEMS.glob("*.toml")
               if not p.name.startswith(("trajopt", "retime")))   # the solver kinds: slower

HOSTILE = st.one_of(
    st.sampled_from([0, -1, 1, 3, 10**18, -10**18, 2**63 - 1, 10**400 // 10**300]),
    st.sampled_from([1e308, -1e308, 1e-320, 1e-12, 0.0, math.nan, math.inf, -math.inf]),
    st.sampled_from(["abc", "", "pi/0", "-" * 500 + "1", "1e999", "2**2**2**2**2"]),
    st.booleans(),
    st.lists(st.sampled_from([0, 1, 1e308, math.nan, "x"]), max_size=7),
    st.just([[1, 2], [3]]),
)


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) \
            else repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return "[" + ", ".join(_value(x) for x in v) + "]"


def _dump(data: dict) -> str:
    return "".join(f"[{table}]\n" + "".join(f"{k} = {_value(v)}\n" for k, v in values.items())
                   for table, values in data.items())


@settings(max_examples=80, derandomize=True, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=st.data())
def test_a_mutated_problem_file_runs_or_says_why(tmp_path, data):
    path = data.draw(st.sampled_from(FILES), label="file")
    problem = tomllib.loads(path.read_text())
    table = data.draw(st.sampled_from([t for t in problem if problem[t]]), label="table")
    key = data.draw(st.sampled_from(sorted(problem[table])), label="key")
    problem[table][key] = data.draw(HOSTILE, label="value")
    mutated = tmp_path / "mutated.toml"
    mutated.write_text(_dump(problem))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            run_problem(load_problem(mutated))
        except OptarmError:
            pass   # refused with optarm's own error: what a bad field must give


def test_the_mutations_cover_every_cheap_kind():
    kinds = {tomllib.loads(p.read_text())["problem"].get("kind", "ik") for p in FILES}
    assert kinds == {"ik", "simulation", "trajectory"}, kinds
    assert len(FILES) >= 40
