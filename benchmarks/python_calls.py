"""Per-call time of optarm's numeric functions against Pinocchio, both called from Python.

For each robot: fk (ee placement), jacobian (ee frame, LOCAL_WORLD_ALIGNED), rnea, mass matrix,
forward dynamics; optarm's `Robot` methods (validated inputs, low-overhead buffers) against the
Pinocchio calls that produce the same numbers. Times are best-of-5 means over 2000 calls at a
fixed random state; the ratio is optarm / Pinocchio (below 1: optarm is faster).

Run: ``python benchmarks/python_calls.py --robots ur5 panda``
"""

from __future__ import annotations

import argparse

import numpy as np
import pinocchio as pin
from _common import machine, markdown_table, per_call

import optarm

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def cases(robot: optarm.Robot, rng: np.random.Generator):
    """(name, optarm call, Pinocchio call) triples at one random state."""
    model = robot.pinocchio_model
    data = model.createData()
    q = rng.uniform(-1, 1, robot.nq)
    qd, qdd, tau = (rng.uniform(-1, 1, robot.nv) for _ in range(3))
    qp = robot.pinocchio_configuration(q)
    fid = [i for i, f in enumerate(model.frames) if f.name == robot.ee_frame][0]

    def pin_fk():
        pin.forwardKinematics(model, data, qp)
        return pin.updateFramePlacement(model, data, fid)

    return [
        ("fk", lambda: robot.fk(q), pin_fk),
        ("jacobian", lambda: robot.jacobian(q),
         lambda: pin.computeFrameJacobian(model, data, qp, fid, LWA)),
        ("rnea", lambda: robot.rnea(q, qd, qdd), lambda: pin.rnea(model, data, qp, qd, qdd)),
        ("mass_matrix", lambda: robot.mass_matrix(q), lambda: pin.crba(model, data, qp)),
        ("forward_dynamics", lambda: robot.forward_dynamics(q, qd, tau),
         lambda: pin.aba(model, data, qp, qd, tau)),
    ]


def run(robots: list[str], seed: int = 0) -> str:
    rng = np.random.default_rng(seed)
    rows = []
    for name in robots:
        robot = optarm.load_robot(name)
        for fn, ours, theirs in cases(robot, rng):
            t_ours, t_pin = per_call(ours), per_call(theirs)
            rows.append([name, fn, f"{t_ours * 1e6:.2f}", f"{t_pin * 1e6:.2f}",
                         f"{t_ours / t_pin:.2f}"])
    return machine() + "\n\n" + markdown_table(
        ["robot", "function", "optarm µs", "Pinocchio µs", "ratio optarm/Pinocchio"], rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", nargs="+", default=["ur5", "panda"])
    args = parser.parse_args()
    print(run(args.robots))


if __name__ == "__main__":
    main()
