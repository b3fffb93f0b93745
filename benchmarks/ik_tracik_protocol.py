"""IK benchmark, TRAC-IK protocol: random q within the limits → FK → IK from the mid-limit seed.

Success: every position axis within `--tol` [m] and every component of the orientation error
(log map) within `--tol` [rad]. Reports the success rate and mean / median / p95 time per solve
for optarm's Gauss-Newton (with and without line search) and, side by side in the same run, a
Pinocchio damped-least-squares loop written as in Pinocchio's inverse-kinematics example.

Run: ``python benchmarks/ik_tracik_protocol.py --robot ur5 --samples 2000``
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
import pinocchio as pin
from _common import machine, markdown_table, stats_ms

import optarm
from optarm import ik


def pose_errors(robot, q, T_target) -> tuple[float, float]:
    """Largest position-axis error [m] and orientation-component error [rad]."""
    T = robot.fk(q)
    dp = np.abs(T[:3, 3] - T_target[:3, 3]).max()
    dR = np.abs(pin.log3(T[:3, :3] @ T_target[:3, :3].T)).max()
    return float(dp), float(dR)


def optarm_gn(robot, line_search: bool):
    def solve(T_target, seed):
        res = ik.solve(robot, ik.Pose(T_target), seed, line_search=line_search, max_iter=100)
        return res.q
    return solve


def pinocchio_dls(robot, eps: float, it_max: int = 1000, dt: float = 1e-1, damp: float = 1e-12):
    """The loop of Pinocchio's IK example (examples/inverse-kinematics.py), on the ee frame."""
    model = robot.pinocchio_model
    data = model.createData()
    fid = [i for i, f in enumerate(model.frames) if f.name == robot.ee_frame][0]

    def solve(T_target, seed):
        oMdes = pin.SE3(T_target[:3, :3], T_target[:3, 3])
        q = robot.pinocchio_configuration(seed)
        for _ in range(it_max):
            pin.framesForwardKinematics(model, data, q)
            iMd = data.oMf[fid].actInv(oMdes)
            err = pin.log(iMd).vector
            if np.linalg.norm(err) < eps:
                break
            J = pin.computeFrameJacobian(model, data, q, fid)
            J = -pin.Jlog6(iMd.inverse()) @ J
            v = -J.T @ np.linalg.solve(J @ J.T + damp * np.eye(6), err)
            q = pin.integrate(model, q, v * dt)
        return q[[model.joints[k + 1].idx_q for k in range(robot.nq)]]
    return solve


def run(robot_name: str, samples: int, tol: float, seed: int) -> str:
    robot = optarm.load_robot(robot_name)
    rng = np.random.default_rng(seed)
    lower = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    upper = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    qs = rng.uniform(lower, upper, (samples, robot.nq))
    targets = [robot.fk(q) for q in qs]
    q_seed = robot.mid_limits
    methods = {
        "optarm gauss-newton": optarm_gn(robot, False),
        "optarm gauss-newton + line search": optarm_gn(robot, True),
        "pinocchio DLS (its IK example)": pinocchio_dls(robot, eps=tol),
    }
    rows = []
    for name, solve in methods.items():
        solve(targets[0], q_seed)  # warm-up: builds what is built once
        times, ok = [], 0
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for T in targets:
                start = time.perf_counter()
                q = solve(T, q_seed)
                times.append(time.perf_counter() - start)
                dp, dR = pose_errors(robot, q, T)
                ok += dp < tol and dR < tol
        s = stats_ms(np.array(times))
        rows.append([name, f"{100 * ok / samples:.2f} %", f"{s['mean']:.3f}",
                     f"{s['median']:.3f}", f"{s['p95']:.3f}"])
    return (f"robot {robot_name}, {samples} samples, seed {seed}, tolerance {tol:g} per axis, "
            f"mid-limit seed\n{machine()}\n\n"
            + markdown_table(["method", "solved", "mean ms", "median ms", "p95 ms"], rows))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="ur5")
    parser.add_argument("--samples", type=int, default=2000)
    parser.add_argument("--tol", type=float, default=1e-5)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    print(run(args.robot, args.samples, args.tol, args.seed))


if __name__ == "__main__":
    main()
