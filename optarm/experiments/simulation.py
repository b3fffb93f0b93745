"""The "simulation" problem kind: the arm released from a state, with damping and end-stops."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from optarm import plots, simulate, viz
from optarm.experiments.schema import Kind, Outcome, Problem
from optarm.status import Status

EXPECT_KEYS = ("max_energy_drift", "min_energy_drift", "min_energy_loss", "max_energy_loss",
               "max_final_speed", "min_final_speed", "max_penetration", "min_penetration",
               "max_travel", "min_travel")


def run(problem: Problem):
    """Simulate and summarise: energy drift and loss, final speed, end-stop penetration."""
    robot = problem.robot()
    sim = problem.reader("simulation")
    stops = problem.reader("end_stops")
    n = robot.nq
    damping = sim.values.get("damping", 0.0)
    damping = sim.vector("damping", n) if isinstance(damping, list) else sim.number("damping", 0.0)
    end_stops = None
    if stops.values:
        end_stops = simulate.EndStops(
            stops.vector("lower", n), stops.vector("upper", n),
            stiffness=stops.number("stiffness", 1e4), damping=stops.number("damping", 1e2))
    log = simulate.run(robot, sim.vector("q0", n), sim.vector("qd0", n, default=np.zeros(n)),
                       sim.number("duration"), dt=sim.number("dt", 1e-3), damping=damping,
                       end_stops=end_stops)
    penetration = 0.0
    if end_stops is not None:
        lower, upper = np.asarray(end_stops.lower), np.asarray(end_stops.upper)
        penetration = float(np.max(np.maximum(log.q - upper, 0) + np.maximum(lower - log.q, 0)))
    summary = {
        "method": "euler", "status": "simulated" if log.status == Status.OK else log.status,
        "iterations": len(log.t) - 1,
        "energy_drift": float(np.abs(log.energy - log.energy[0]).max()),
        "energy_loss": float(log.energy[0] - log.energy[-1]),
        "final_speed": float(np.abs(log.qd[-1]).max()), "penetration": penetration,
        "travel": float(np.abs(np.diff(log.q, axis=0)).sum()),
        "run_time": log.run_time, "q": log.q[-1].tolist(),
    }
    return log, summary


def plot(outcome: Outcome, path: Path) -> Path:
    """The simulation traces and the energy."""
    robot = outcome.problem.robot()
    return plots.simulation(outcome.result, path, names=robot.joint_names,
                            title=outcome.problem.name)


def scene(outcome: Outcome) -> viz.Scene:
    """The motion, animated."""
    log = outcome.result
    s = viz.Scene()
    drawing = s.add_robot(outcome.problem.robot(), log.q[0])
    s.animate(drawing, log.t, log.q)
    return s


KIND = Kind(
    tables={"simulation": ("q0", "qd0", "duration", "dt", "damping"),
            "end_stops": ("lower", "upper", "stiffness", "damping"), "expect": EXPECT_KEYS},
    run=run,
    plot=plot,
    scene=scene,
)
