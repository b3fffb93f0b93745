"""trajectory.retime against toppra, trajectory.optimize against OpTaS, side by side in one run.

    python benchmarks/trajectory_vs_peers.py [--repeats 20] [--only retime] [--out FILE]

- retime: UR5, 5 seeded waypoints, grid 200, the URDF's velocity limits, 6 rad/s² and 60 % of
  the URDF's effort; toppra 0.6 configured as its examples do (`SplineInterpolator`,
  `JointVelocityConstraint`, `JointAccelerationConstraint` and `JointTorqueConstraint` with
  Pinocchio's RNEA, `TOPPRA(..., gridpoints=...)`, `compute_trajectory`). Times include building
  the constraints (toppra evaluates them inside its call).
- optimize: UR5, 50 knots, fixed 2 s, rest to rest, joint and velocity limits, minimum jerk,
  with and without the URDF's torque limits, fatrop and IPOPT; OpTaS (`pyoptas`) on the same
  problem as PEERS.md describes it (no torque limits: OpTaS has none), IPOPT, warm-started the
  same way (the straight line). Minimum time with 6 rad/s² and torque limits.
Median wall time over `--repeats` solves after one warm-up (compilation excluded).
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin

from optarm import load_robot, trajectory
from optarm.robot.registry import SHIPPED, URDF_DIR

Q0 = np.array([0.0, -1.2, 1.0, -0.5, 0.6, 0.0])
Q1 = np.array([1.2, -0.4, -0.9, 0.8, -0.7, 1.5])


def median_time(run, repeats):
    run()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        out = run()
        times.append(time.perf_counter() - start)
    return statistics.median(times), out


def toppra_run(robot, waypoints, acc, effort, grid):
    import toppra as ta

    ta.setup_logging("ERROR")
    model, data = robot.pinocchio_model, robot.pinocchio_model.createData()
    v = robot.velocity_limit

    def run(whole: bool = False):
        path = ta.SplineInterpolator(np.linspace(0, 1, len(waypoints)), waypoints)
        rows = [ta.constraint.JointVelocityConstraint(np.vstack([-v, v]).T),
                ta.constraint.JointAccelerationConstraint(np.vstack([-acc, acc]).T),
                ta.constraint.JointTorqueConstraint(
                    lambda q, qd, qdd: pin.rnea(model, data, q, qd, qdd),
                    np.vstack([-effort, effort]).T, np.zeros(robot.nq))]
        algorithm = ta.algorithm.TOPPRA(rows, path, gridpoints=np.linspace(0, 1, grid + 1))
        trajectory = algorithm.compute_trajectory()
        return trajectory if whole else trajectory.duration
    return run


def worst_ratio(robot, q, qd, qdd, acc, effort) -> float:
    """The largest |q̇|/v, |q̈|/a, |τ|/τ_max over dense samples of a timed motion."""
    tau = robot.batch("rnea", q, qd, qdd)
    return float(max((np.abs(qd) / robot.velocity_limit).max(), (np.abs(qdd) / acc).max(),
                     (np.abs(tau) / effort).max()))


def optas_run(urdf, knots, duration):
    import optas

    robot = optas.RobotModel(urdf_filename=str(urdf), time_derivs=[0, 1, 2])
    name = robot.get_name()
    builder = optas.OptimizationBuilder(knots, robots=[robot], derivs_align=True)
    dt = duration / (knots - 1)
    q_start = builder.add_parameter("q_start", robot.ndof)
    q_goal = builder.add_parameter("q_goal", robot.ndof)
    Q = builder.get_model_states(name)
    dQ = builder.get_model_states(name, time_deriv=1)
    ddQ = builder.get_model_states(name, time_deriv=2)
    builder.integrate_model_states(name, time_deriv=1, dt=dt)
    builder.integrate_model_states(name, time_deriv=2, dt=dt)
    builder.add_equality_constraint("start", Q[:, 0], q_start)
    builder.add_equality_constraint("goal", Q[:, -1], q_goal)
    builder.add_equality_constraint("start_rest", dQ[:, 0])
    builder.add_equality_constraint("goal_rest", dQ[:, -1])
    builder.enforce_model_limits(name, time_deriv=0)
    builder.enforce_model_limits(name, time_deriv=1)
    jerk = (ddQ[:, 1:] - ddQ[:, :-1]) / dt
    builder.add_cost_term("jerk", optas.sumsqr(jerk) * dt)
    solver = optas.CasADiSolver(builder.build()).setup(
        "ipopt", {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes"})
    line = np.linspace(Q0, Q1, knots).T

    def run():
        solver.reset_parameters({"q_start": Q0, "q_goal": Q1})
        solver.reset_initial_seed({f"{name}/q": line})
        solver.solve()
        return solver.stats()["return_status"], solver.stats()["iter_count"]
    return run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--out", type=Path, default=None,
                        help="default benchmarks/results/trajectory.md (retime.md with --only)")
    parser.add_argument("--only", choices=("retime",), default=None,
                        help="only the retime rows (toppra; no OpTaS needed)")
    args = parser.parse_args()
    if args.out is None:
        args.out = Path("benchmarks/results/" + ("retime.md" if args.only else "trajectory.md"))
    warnings.simplefilter("ignore")
    robot = load_robot("ur5")
    rng = np.random.default_rng(0)
    waypoints = np.array([robot.lower + (robot.upper - robot.lower) * (0.3 + 0.4 * rng.random(6))
                          for _ in range(5)])
    acc, effort = np.full(6, 6.0), 0.6 * robot.effort_limit
    lines = [f"# Trajectories side by side ({platform.processor() or platform.machine()}, "
             f"{args.repeats} repeats, median)", "",
             "| problem | method | time [ms] | result |", "|---|---|---|---|"]
    t_ours, ours = median_time(lambda: trajectory.retime(robot, waypoints, acceleration_limit=acc,
                                                         effort_limit=effort), args.repeats)
    t_peer, peer = median_time(toppra_run(robot, waypoints, acc, effort, 200), args.repeats)
    times = np.linspace(0, ours.duration, 20001)
    worst_ours = worst_ratio(robot, *ours.sample(times), acc, effort)
    t_coll, coll = median_time(lambda: trajectory.retime(
        robot, waypoints, acceleration_limit=acc, effort_limit=effort,
        discretization="collocation"), args.repeats)
    worst_coll = worst_ratio(robot, *coll.sample(np.linspace(0, coll.duration, 20001)), acc,
                             effort)
    theirs = toppra_run(robot, waypoints, acc, effort, 200)(whole=True)
    times = np.linspace(0, theirs.duration, 20001)
    worst_theirs = worst_ratio(robot, theirs(times), theirs(times, 1), theirs(times, 2), acc,
                               effort)
    lines += [f"| retime, grid 200, torque limits | optarm | {1e3 * t_ours:.2f} | "
              f"{ours.duration:.4f} s, grid {len(ours.s) - 1}, worst limit ratio on 20 001 "
              f"samples {worst_ours:.4f} |",
              f"| | optarm, collocation | {1e3 * t_coll:.2f} | {coll.duration:.4f} s, worst "
              f"limit ratio {worst_coll:.4f} |",
              f"| | toppra | {1e3 * t_peer:.2f} | {peer:.4f} s, worst limit ratio "
              f"{worst_theirs:.4f} |"]
    for label, kwargs in [] if args.only else [
            ("min jerk 2 s, torque limits", dict(duration=2.0, cost="jerk")),
                          ("min jerk 2 s, no torque limits",
                           dict(duration=2.0, cost="jerk", effort_limit=np.inf)),
                          ("min time, 6 rad/s², torque limits",
                           dict(acceleration_limit=6.0))]:
        for solver in ("fatrop", "ipopt"):
            t, traj = median_time(lambda kw=kwargs, s=solver: trajectory.optimize(
                robot, Q0, Q1, knots=50, solver=s, **kw), args.repeats)
            used = "→".join(a[0] for a in traj.attempts)
            lines.append(f"| {label} | optarm {solver} | {1e3 * t:.1f} | {traj.status}, "
                         f"{traj.iterations} it ({used}), {traj.duration:.3f} s, "
                         f"cost {traj.cost:.4g} |")
        if "min jerk" in label and "no torque" in label:
            urdf = URDF_DIR / SHIPPED["ur5"][0]
            t, (status, iters) = median_time(optas_run(urdf, 50, 2.0), args.repeats)
            lines.append(f"| {label} | OpTaS (IPOPT) | {1e3 * t:.1f} | {status}, {iters} it |")
    text = "\n".join(lines) + "\n"
    print(text)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)


if __name__ == "__main__":
    main()
