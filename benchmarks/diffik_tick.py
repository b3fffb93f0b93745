"""Differential IK per control tick, side by side in one run: optarm, placo, pink and mink.

The problem (benchmarks/peers/common.py): a frame task on the end effector (position weight 1,
orientation 0.3) towards the pose of a seeded random configuration, a posture task (1e-2)
towards the middle of the limits, configuration limits (gain 0.5) and the URDF's velocity
limits, dt = 1 ms, damping 1e-12, from the middle of the limits perturbed by a seeded 0.1 rad;
a closed loop of `--ticks` ticks (q += v·dt), each peer configured as its authors show
(benchmarks/peers/tick_*.py say how). Per tick: the solve call's median, and with the peer's
own kinematics update (pink, mink: ``integrate_inplace``; placo: ``update_kinematics``; optarm's
tick evaluates its kinematics inside the call). optarm's C time is measured inside C.

Also: optarm with the UR5's 13 self-collision pairs (min_distance 5 mm); optarm with the same
pose assigned before every tick (what an assignment costs) and with a new pose every tick (the
target circling 2 cm once over the run, `common.moving_target`; placo too, its
``frame_task.T_world_frame = T`` inside the timing as optarm's ``task.target = T``); and a 10
s closed loop at 1 kHz (10 000 ticks) from Python, with fixed targets (the loop in C) and with
a targets callable (the loop in Python). Every optarm row warms up 1 000 ticks first (a
separate controller of the same structure).

Run: ``python benchmarks/diffik_tick.py --placo PLACO_VENV/bin/python --mink
MINK_VENV/bin/python`` (placo and mink each in their own virtual environment: ``pip install
placo``; ``pip install mink mujoco daqp``; pink is optarm's ``peers`` extra). Results in
``benchmarks/results/diffik_tick.md``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from _common import machine, markdown_table

import optarm
from optarm import ik
from optarm.collision import CollisionModel

PEERS = Path(__file__).parent / "peers"
sys.path.insert(0, str(PEERS))
import common  # noqa: E402  (the peers' shared problem)
import make_urdfs  # noqa: E402


def _optarm_tick(name: str, ticks: int, seed: int, collision: bool,
                 moving: str | None = None) -> dict:
    """optarm's closed loop; `moving`: "circle" (a new pose every tick, common.moving_target)
    or "same" (the same pose assigned every tick: the assignment's own cost)."""
    robot = optarm.load_robot(name)
    p = common.problem(name, seed)
    order = [p.joint_names.index(j) for j in robot.joint_names]
    q = p.q_start[order].copy()
    T = robot.fk(p.q_target[order])
    cm = CollisionModel(robot) if collision else None
    controller = ik.VelocityController(
        robot, [ik.Pose(T, weight=[1, 1, 1, 0.3, 0.3, 0.3]), ik.Posture(p.q_mid[order], 1e-2)],
        common.DT, damping=common.DAMPING, collision=cm, min_distance=0.005 if cm else 0.0)
    warm = ik.VelocityController(robot, [ik.Pose(T), ik.Posture(p.q_mid[order], 1e-2)],
                                 common.DT, damping=common.DAMPING, collision=cm,
                                 min_distance=0.005 if cm else 0.0)
    for _ in range(1000):   # (the first ticks of a process run slower: caches, clocks)
        warm.step(q)
    controller.step(q)
    python, c = [], []
    task = controller.tasks[0]
    for tick in range(ticks):
        target = None
        if moving == "circle":   # (prepared outside the timing, as for the peers)
            target = T.copy()
            target[:3, 3] = common.moving_target(T[:3, 3], tick, ticks)
        elif moving == "same":
            target = T
        start = time.perf_counter()
        if target is not None:
            task.target = target
        qd = controller.step(q)
        python.append(time.perf_counter() - start)
        c.append(controller.info.solve_time)
        q = q + qd * common.DT
    return {"median_us": 1e6 * float(np.median(python)), "p95_us": 1e6 * float(
        np.percentile(python, 95)), "c_median_us": 1e6 * float(np.median(c)),
        "final_position_error_m": float(np.linalg.norm(robot.fk(q)[:3, 3] - T[:3, 3])),
        "pairs": 0 if cm is None else len(cm.pairs)}


def _peer(python: str | None, script: str, name: str, ticks: int, seed: int,
          moving: bool = False) -> dict | str:
    if python is None:
        return "not run (no environment given)"
    out = subprocess.run([python, str(PEERS / script), "--robot", name, "--ticks", str(ticks),
                          "--seed", str(seed), "--json", *(["--moving"] if moving else [])],
                         capture_output=True, text=True)
    if out.returncode != 0:
        return f"failed: {out.stderr.strip().splitlines()[-1] if out.stderr else out.returncode}"
    return json.loads(out.stdout.strip().splitlines()[-1])


def _loops(seed: int) -> list[list[str]]:
    robot = optarm.load_robot("ur5")
    p = common.problem("ur5", seed)
    order = [p.joint_names.index(j) for j in robot.joint_names]
    T = robot.fk(p.q_target[order])
    rows = []
    for label, targets in (("fixed targets (the loop in C)", None),
                           ("a targets callable (the loop in Python)", lambda t: None)):
        controller = ik.VelocityController(robot, [ik.Pose(T, weight=[1, 1, 1, 0.3, 0.3, 0.3]),
                                                   ik.Posture(p.q_mid[order], 1e-2)],
                                           common.DT, gains=0.01)
        ik.servo(controller, p.q_start[order], 0.1, targets=targets)   # warm
        log = ik.servo(controller, p.q_start[order], 10.0, targets=targets)
        rows.append(["ur5", label, str(len(log.qd)), f"{log.run_time:.4f}",
                     f"{log.final_error:.2e}"])
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", nargs="+", default=["ur5", "panda"])
    parser.add_argument("--ticks", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--placo", default=None, help="the Python of placo's environment")
    parser.add_argument("--mink", default=None, help="the Python of mink's environment")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/diffik_tick.md"))
    args = parser.parse_args()
    make_urdfs.main()
    rows, notes = [], []
    for name in args.robots:
        results = {"optarm": _optarm_tick(name, args.ticks, args.seed, False)}
        if name == "ur5":
            pairs = len(CollisionModel(optarm.load_robot(name)).pairs)
            results[f"optarm + {pairs} self pairs"] = _optarm_tick(name, args.ticks, args.seed,
                                                                   True)
        results["optarm, the same pose assigned every tick"] = _optarm_tick(
            name, args.ticks, args.seed, False, "same")
        results["optarm, a new pose every tick"] = _optarm_tick(name, args.ticks, args.seed,
                                                                False, "circle")
        for peer, python, script in (("placo", args.placo, "tick_placo.py"),
                                     ("pink", sys.executable, "tick_pink.py"),
                                     ("mink", args.mink, "tick_mink.py")):
            results[peer] = _peer(python, script, name, args.ticks, args.seed)
            if peer == "placo":
                results["placo, a new pose every tick"] = _peer(python, script, name,
                                                                args.ticks, args.seed, True)
        placo = results["placo"]
        reference = None if isinstance(placo, str) else placo["median_us"] + placo.get(
            "update_median_us", 0.0)
        for solver, r in results.items():
            if isinstance(r, str):
                notes.append(f"{name} {solver}: {r}")
                continue
            total = r["median_us"] + r.get("update_median_us", 0.0)
            rows.append([name, solver, f"{r['median_us']:.2f}",
                         f"{r['c_median_us']:.2f}" if "c_median_us" in r else "-",
                         f"{total:.2f}", f"{r['p95_us']:.2f}",
                         "-" if reference is None else f"{total / reference:.3f}",
                         f"{r['final_position_error_m']:.3g}",
                         r.get("qp_solver", "optarm box QP" if not r.get("pairs")
                               else "optarm dual active set")])
    text = "\n".join([
        "# Differential IK per control tick", "", machine(), "",
        "Command: `python benchmarks/diffik_tick.py --placo PLACO_VENV/bin/python --mink "
        f"MINK_VENV/bin/python` ({args.ticks} ticks of a closed loop per row, seed "
        f"{args.seed})", "",
        markdown_table(["robot", "solver", "solve µs (median)", "in C µs", "tick µs (with the "
                        "peer's kinematics update)", "solve p95 µs", "tick / placo",
                        "final position error m", "QP"], rows), "",
        *(f"- {n}" for n in notes), "",
        "## A 10 s closed loop at 1 kHz from Python (UR5, gain 0.01)", "",
        markdown_table(["robot", "loop", "ticks", "wall s", "final error"], _loops(args.seed)),
        ""])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
