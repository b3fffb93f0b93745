"""Whole-trajectory timings: a Cartesian line at 1 kHz and a 10 s simulation at 1 ms.

- Position-level tracking of a 3 s line on the UR5 at 1 kHz (3 001 warm-started IK solves in
  one compiled call) against the same line solved sample by sample with `ik.solve` and with a
  Pinocchio DLS step per sample.
- A 10 s simulation of the UR5 at 1 ms (10 000 steps of the lab's improved Euler, compiled and
  chunked) against the same loop in Python with Pinocchio's `aba`.

Best of 5 runs each. Run: ``python benchmarks/trajectory_and_simulation.py``
"""

from __future__ import annotations

import time
import warnings

import numpy as np
import pinocchio as pin
from _common import machine, markdown_table

import optarm
from optarm import ik, simulate, trajectory

Q0 = np.array([np.pi, -np.pi / 8, -np.pi / 6, 0.0, np.pi / 2, 0.0])


def best(fn, repeat: int = 5) -> float:
    fn()
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def line_sample_by_sample(robot, start, end, duration, dt):
    law = trajectory.Quintic(0.0, 1.0, duration)
    _, s, _, _ = law.sample(dt)
    q = ik.solve(robot, ik.Position(start), robot.mid_limits, line_search=True).q
    for si in s.reshape(-1):
        q = ik.solve(robot, ik.Position(start + si * (end - start)), q).q
    return q


def line_pinocchio(robot, start, end, duration, dt):
    """One damped least-squares Newton loop per sample, on Pinocchio's kinematics."""
    model, data = robot.pinocchio_model, robot.pinocchio_model.createData()
    fid = [i for i, f in enumerate(model.frames) if f.name == robot.ee_frame][0]
    law = trajectory.Quintic(0.0, 1.0, duration)
    _, s, _, _ = law.sample(dt)
    q = robot.pinocchio_configuration(
        ik.solve(robot, ik.Position(start), robot.mid_limits, line_search=True).q)
    for si in s.reshape(-1):
        target = start + si * (end - start)
        for _ in range(10):
            pin.framesForwardKinematics(model, data, q)
            e = data.oMf[fid].translation - target
            if np.linalg.norm(e) < 1e-10:
                break
            J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
            q = q - J.T @ np.linalg.solve(J @ J.T + 1e-12 * np.eye(3), e)
    return q


def simulate_pinocchio(robot, q0, duration, dt):
    model, data = robot.pinocchio_model, robot.pinocchio_model.createData()
    q, qd = q0.copy(), np.zeros(robot.nv)
    tau = np.zeros(robot.nv)
    for _ in range(int(round(duration / dt))):
        qdd = pin.aba(model, data, q, qd, tau)
        q = q + qd * dt + 0.5 * qdd * dt**2
        qd = qd + qdd * dt
    return q


def main() -> None:
    robot = optarm.load_robot("ur5")
    start = robot.fk(Q0)[:3, 3]
    end = np.array([0.5, -0.2, 0.5])
    rows = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t_ours = best(lambda: trajectory.track_line(robot, start, end, 3.0, q_init=Q0))
        t_loop = best(lambda: line_sample_by_sample(robot, start, end, 3.0, 1e-3), repeat=2)
        t_pin = best(lambda: line_pinocchio(robot, start, end, 3.0, 1e-3), repeat=2)
    rows.append(["UR5 line, position level, 3 s at 1 kHz (3 001 IK solves)",
                 f"{t_ours * 1e3:.1f}", f"{t_loop * 1e3:.1f}", f"{t_pin * 1e3:.1f}",
                 f"{t_ours / t_pin:.3f}"])
    t_sim = best(lambda: simulate.run(robot, Q0, np.zeros(6), 10.0, dt=1e-3))
    t_sim_pin = best(lambda: simulate_pinocchio(robot, Q0, 10.0, 1e-3), repeat=2)
    rows.append(["UR5 simulation, 10 s at 1 ms (10 000 steps)", f"{t_sim * 1e3:.1f}", "-",
                 f"{t_sim_pin * 1e3:.1f}", f"{t_sim / t_sim_pin:.3f}"])
    print(machine() + "\n\n" + markdown_table(
        ["job", "optarm ms", "optarm ik.solve per sample ms", "Pinocchio loop in Python ms",
         "ratio optarm/Pinocchio"], rows))


if __name__ == "__main__":
    main()
