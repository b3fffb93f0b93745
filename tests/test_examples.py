"""Every example runs headless as a smoke test."""

from __future__ import annotations

import inspect
import runpy
from pathlib import Path

import pytest

EXAMPLES = sorted((Path(__file__).parents[1] / "examples").glob("[0-9]*.py"))


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_runs(path, capsys, tmp_path):
    namespace = runpy.run_path(str(path))
    main = namespace["main"]
    if "out" in inspect.signature(main).parameters:  # examples that write files: here
        main(str(tmp_path))
    else:
        main()
    assert capsys.readouterr().out.strip()


def test_examples_exist():
    assert EXAMPLES
