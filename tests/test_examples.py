"""Every example runs headless as a smoke test."""

from __future__ import annotations

import runpy
from pathlib import Path

import pytest

EXAMPLES = sorted((Path(__file__).parents[1] / "examples").glob("[0-9]*.py"))


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_runs(path, capsys):
    namespace = runpy.run_path(str(path))
    namespace["main"]()
    assert capsys.readouterr().out.strip()


def test_examples_exist():
    assert EXAMPLES
