#!/usr/bin/env python3
"""One differential-IK tick of placo (C++ KinematicsSolver on Pinocchio 3), timed over a
closed loop.

Run with its own venv (placo pins pin 3.x):
    PLACO_VENV/bin/python benchmarks/peers/tick_placo.py --robot ur5 --ticks 300 --seed 0 --json

Problem (see common.py), in placo's terms (its getting-started / joint-limits docs):
  solver = KinematicsSolver(RobotWrapper(mesh-free URDF)); solver.mask_fbase(True)
  add_frame_task(ee, T_target).configure("ee", "soft", w_pos, w_ori)
  add_joints_task() toward the middle of the limits, configure("posture", "soft", w_post)
  enable_joint_limits(True), enable_velocity_limits(True), solver.dt = 1 ms
  solver.problem.regularization = 1e-12 (placo's internal L2 term on dq; default 1e-8)
  loop: solver.solve(True) (dq = v dt applied to the robot state), robot.update_kinematics()

Weights: placo's soft weight w multiplies the squared residual (P += w AᵀA), while pink's and
mink's costs c multiply the residual (objective ||c·e||², i.e. weight c²). With
--weights squared (default) placo gets w = c² = (1, 0.09, 1e-4), the same QP objective as
pink/mink with costs (1, 0.3, 1e-2); --weights literal passes (1, 0.3, 1e-2) as the weights
(the configuration PEERS.md's earlier figure used).
Differences placo keeps (no parameter for them): its joint limits are hard q + dq within
[lower, upper] (no 0.5 gain), its frame task is decoupled position + orientation (pink/mink
use the SE(3) log), its QP solver is eiquadprog, and its model has a floating base whose 6
masked DoFs are eliminated as equality constraints in every solve.
Timed: the `solver.solve(True)` call only (it updates every task's A, b from the cached
kinematics, builds the QP, solves it and integrates q); `robot.update_kinematics()` is
reported apart (update_median_us).
"""
from __future__ import annotations

import importlib.metadata as md
import time

import common as c
import numpy as np
import pinocchio as pin
import placo


def main() -> None:
    args = c.parse_args("placo", ("--weights", dict(choices=("squared", "literal"),
                                                     default="squared")))
    prob = c.problem(args.robot, args.seed)
    square = (lambda w: w * w) if args.weights == "squared" else (lambda w: w)
    w_pos, w_ori, w_post = map(square, (c.POSITION_WEIGHT, c.ORIENTATION_WEIGHT,
                                         c.POSTURE_WEIGHT))

    robot = placo.RobotWrapper(str(prob.urdf))
    assert sorted(robot.joint_names()) == sorted(prob.joint_names), list(robot.joint_names())
    velocity = np.array([robot.model.velocityLimit[robot.get_joint_v_offset(n)]
                         for n in prob.joint_names])
    assert np.allclose(velocity, prob.velocity)

    def set_q(q_named: np.ndarray) -> None:
        for name, value in zip(prob.joint_names, q_named, strict=True):
            robot.set_joint(name, float(value))
        robot.update_kinematics()

    def get_q() -> np.ndarray:
        return np.array([robot.get_joint(name) for name in prob.joint_names])

    set_q(prob.q_target)
    T_target = robot.get_T_world_frame(prob.ee_frame).copy()
    set_q(prob.q_start)

    solver = placo.KinematicsSolver(robot)
    solver.mask_fbase(True)
    solver.problem.regularization = c.DAMPING
    frame_task = solver.add_frame_task(prob.ee_frame, T_target)
    frame_task.configure("ee", "soft", w_pos, w_ori)
    posture_task = solver.add_joints_task()
    posture_task.set_joints({n: float(q) for n, q in
                             zip(prob.joint_names, prob.q_mid, strict=True)})
    posture_task.configure("posture", "soft", w_post)
    solver.enable_joint_limits(True)
    solver.enable_velocity_limits(True)
    solver.dt = c.DT

    solve_s, update_s, q_path = [], [], [get_q()]
    clock = time.perf_counter
    for tick in range(args.ticks):
        if args.moving:   # a new pose to reach every tick (prepared outside the timing)
            target = T_target.copy()
            target[:3, 3] = c.moving_target(T_target[:3, 3], tick, args.ticks)
        t0 = clock()
        if args.moving:
            frame_task.T_world_frame = target
        solver.solve(True)          # dq = v dt, applied: q <- integrate(q, dq)
        t1 = clock()
        robot.update_kinematics()   # FK + frame Jacobians for the next tick
        t2 = clock()
        solve_s.append(t1 - t0)
        update_s.append(t2 - t1)
        q_path.append(get_q())

    T = robot.get_T_world_frame(prob.ee_frame)
    c.report(args, peer="placo", version=md.version("placo"), solve_s=solve_s,
             update_s=update_s,
             position_error=np.linalg.norm(T[:3, 3] - T_target[:3, 3]),
             orientation_error=c.rotation_angle(T[:3, :3].T @ T_target[:3, :3]),
             target_position=T_target[:3, 3], qp_solver="eiquadprog (built in)",
             q_path=q_path, prob=prob,
             settings=(f"add_frame_task({prob.ee_frame!r}).configure('ee', 'soft', {w_pos:g}, "
                       f"{w_ori:g}) + add_joints_task(mid-limits).configure('posture', 'soft', "
                       f"{w_post:g}) [weights {args.weights}]; mask_fbase(True); "
                       f"enable_joint_limits(True) (hard, no gain); enable_velocity_limits(True)"
                       f" (URDF); dt={c.DT}; problem.regularization={c.DAMPING}; "
                       f"pin {pin.__version__}; timed: solver.solve(True) only; "
                       f"urdf={prob.urdf.name}"))


if __name__ == "__main__":
    main()
