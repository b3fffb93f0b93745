"""The README's Python example runs as written."""

from __future__ import annotations

from pathlib import Path

import numpy as np

README = Path(__file__).parents[1] / "README.md"


def test_readme_use_block_runs(tmp_path, monkeypatch):
    text = README.read_text()
    block = text[text.index("## Use"):]
    start = block.index("```python") + len("```python")
    code = block[start:block.index("```", start)]
    monkeypatch.chdir(tmp_path)  # it writes out/ur4.c and out/ur4_ik.c
    names: dict = {}
    exec(compile(code, "README.md", "exec"), names)
    assert names["res"].converged and names["batch"].converged.mean() > 0.99
    assert names["log"].status == "ok" and names["lib"].fk(names["q0"]).shape == (4, 4)
    np.testing.assert_allclose(names["lib"].fk(names["q0"]), names["robot"].fk(names["q0"]),
                               atol=1e-12)
    header, solver = (tmp_path / "out" / "ur4.h").read_text(), \
        (tmp_path / "out" / "ur4_ik.h").read_text()
    assert all(f"ur4_{f}(" in header for f in ("fk", "jacobian", "rnea"))   # (not replaced)
    assert "int ur4_ik_ik_position_roll_solve(" in solver


def test_readme_quick_start_has_two_commands_and_ci_runs_the_second():
    text = README.read_text()
    block = text[text.index("## Quick start"):]
    block = block[block.index("```bash") + 7:block.index("```", block.index("```bash") + 7)]
    commands = [line for line in block.strip().splitlines() if line.strip()]
    assert len(commands) == 2
    ci = (README.parent / ".ci" / "run").read_text()
    assert commands[1] in ci.splitlines()


def _python_blocks(text: str) -> list[tuple[int, str]]:
    blocks, start = [], 0
    while (start := text.find("```python\n", start)) >= 0:
        end = text.index("```", start + 10)
        blocks.append((text.count("\n", 0, start) + 2, text[start + 10:end]))
        start = end
    return blocks


def test_every_readme_python_block_runs_as_written(tmp_path, monkeypatch):
    """Each block sets up what it uses (no name it never defines) and runs."""
    import warnings

    import optarm
    from optarm.ik.result import IKWarning

    monkeypatch.chdir(tmp_path)
    blocks = _python_blocks(README.read_text())
    assert len(blocks) >= 5
    for line, code in blocks:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optarm.URDFWarning)   # (Baxter's mimic fingers)
            warnings.simplefilter("error", optarm.SolveWarning)   # every solve succeeds
            warnings.simplefilter("error", IKWarning)
            exec(compile("\n" * (line - 1) + code, "README.md", "exec"), {})
