"""The command line: output and error lines."""

from __future__ import annotations

import subprocess
import sys

from optarm.cli import main


def test_info_ur4(capsys):
    assert main(["info", "ur4"]) == 0
    out = capsys.readouterr().out
    assert "ur4: 4 moving joints, end-effector frame 'ee_link'" in out
    for name in ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint"):
        assert name in out
    assert "(0 1 0)" in out and "-3.14159" in out


def test_info_unknown_robot_is_one_line_and_exit_2():
    proc = subprocess.run([sys.executable, "-m", "optarm", "info", "nope"],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Unknown robot 'nope'" in lines[0]
