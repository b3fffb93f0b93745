"""The command line: output and error lines."""

from __future__ import annotations

import os
import select
import signal
import socket
import subprocess
import sys
import time

import pytest
from conftest import PROBLEMS_DIR

import optarm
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


def _one_error_line(*args: str, timeout: float = 600) -> str:
    proc = subprocess.run([sys.executable, "-m", "optarm", *args], capture_output=True,
                          text=True, timeout=timeout)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    return lines[0]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_view_ports_out_of_range_or_in_use_are_one_line():
    for port in ("99999", "-5", "65536"):
        line = _one_error_line("view", "ur4", "--port", port)
        assert f"'port' option of viz.LiveViewer must be an integer in [1, 65535]. Got {port}" \
            in line
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        line = _one_error_line("view", "ur4", "--port", str(port))
    assert f"cannot listen on 127.0.0.1:{port}: Address already in use" in line


def _listening(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


def _first_line(proc: subprocess.Popen, timeout: float) -> str:
    """The first line the process prints, or (after `timeout` s, a hang guard only: no bound on
    wall time is asserted) what it printed to stderr."""
    ready, _, _ = select.select([proc.stdout], [], [], timeout)
    if not ready:
        proc.kill()
        return "no line within the hang guard; stderr: " + proc.stderr.read()
    return proc.stdout.readline()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_the_meshcat_server_ends_with_the_viewer(sig):
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "optarm", "view", "ur4", "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = _first_line(proc, timeout=600)
        assert f"http://127.0.0.1:{port}/static/" in line, line
        assert _listening(port)
        proc.send_signal(sig)
        proc.wait(timeout=600)
        deadline = time.monotonic() + 600
        while _listening(port) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not _listening(port), f"the server outlived the viewer ({sig.name})"
    finally:
        proc.kill()


def test_output_paths_that_cannot_be_written_are_one_line(tmp_path):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    problem = str(PROBLEMS_DIR / "constrained_qp_box_elbow_down.toml")
    study = tmp_path / "study.toml"
    study.write_text('[study]\nname = "s"\nseed = 1\nsamples = 2\nregime = "random"\n'
                     'tolerance = 1e-5\ntime_budget = 0.005\nrobots = ["ur4"]\n'
                     'task = "position"\nrestarts = 0\nmethods = ["qp"]\n')
    cases = [
        (("solve", problem, "--plot", str(a_file)), "of optarm solve --plot is a file"),
        (("solve", problem, "--plot", "/proc/optarm/x"), "Cannot create the output directory"),
        (("compare", str(study), "--out", str(a_file)), "of run_study is a file"),
        (("compare", str(study), "--out", "/dev/null"), "of run_study is a file"),
        (("view", "ur4", "--html", str(a_file / "x.html")), "of optarm view --html is a file"),
        (("view", "ur4", "--html", str(tmp_path)), "is a folder; name a file in it"),
        (("view", "ur4", "--html", ""), "must not be empty"),
        (("view", "ur4", "--html", "/proc/x.html"), "Cannot write /proc/x.html"),
        (("codegen", "ur4", "--out", "/dev/null"), "is a file"),
    ]
    for args, message in cases:
        assert message in _one_error_line(*args), args
    assert a_file.read_text() == "x"


@pytest.mark.parametrize("option, name, message", [
    ("--controller", "ik_free_yaw.toml", 'a controller comes from a problem of kind "servo"'),
    ("--problem", "servo_ur5_pose.toml", "exports with --controller"),
])
def test_codegen_of_a_file_of_the_wrong_kind_is_one_line(tmp_path, option, name, message):
    line = _one_error_line("codegen", "ur5", option, str(PROBLEMS_DIR / name), "--out",
                           str(tmp_path / "out"))
    assert message in line


def test_special_files_and_configurations_outside_the_limits_are_one_line(tmp_path):
    fifo = tmp_path / "problem.toml"
    os.mkfifo(fifo)
    assert "it is not a regular file" in _one_error_line("solve", str(fifo))
    line = _one_error_line("view", "ur4", "--q", "1e308", "0", "0", "0", "--html",
                           str(tmp_path / "v.html"))
    assert "joint 'shoulder_pan_joint' at 1e+308 is outside its limits" in line


def test_a_study_caps_its_workers_and_names_a_bad_dask_address(tmp_path):
    from optarm.study import runner

    with pytest.warns(optarm.SolveWarning, match="1000000 workers asked"):
        assert runner._workers(1_000_000) == len(os.sched_getaffinity(0))
    with pytest.raises(optarm.InputError, match="'workers' option of run_study"):
        runner._workers(0)
    with pytest.raises(optarm.InputError, match="The Dask scheduler address 'bogus' is not one"):
        runner._run_dask(None, [], "bogus")


def test_robots_lists_every_name_and_info_names_joints_that_do_not_move_the_tool(capsys):
    assert main(["robots"]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert lines[0].split() == ["robot", "nq", "end-effector", "frame", "source"]
    assert "ur5      6   ee_link" in out and any(
        line.split()[:3] == ["baxter", "17", "left_gripper"] for line in lines)
    assert main(["info", "z1"]) == 0
    assert "joints that do not move 'link06' (1): jointGripper" in capsys.readouterr().out
