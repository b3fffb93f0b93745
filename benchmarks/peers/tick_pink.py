#!/usr/bin/env python3
"""One differential-IK tick of pink (pin-pink, on Pinocchio), timed over a closed loop.

Run with optarm's venv (pink is installed there; nothing is installed into it):
    python benchmarks/peers/tick_pink.py --robot ur5 --ticks 300 --seed 0 --json

Problem (see common.py): FrameTask(ee, position_cost=1, orientation_cost=0.3) toward the FK of
a seeded random configuration, PostureTask(cost=1e-2) toward the middle of the limits,
ConfigurationLimit(gain 0.5) + VelocityLimit (the URDF's), dt = 1 ms, damping 1e-12.
Timed: the `pink.solve_ik(...)` call only (it builds the task Jacobians/errors from the
kinematics cached in the Configuration, assembles the QP and calls the backend); the
kinematics refresh that follows in `configuration.integrate_inplace` is reported apart
(update_median_us).
"""
from __future__ import annotations

import importlib.metadata as md
import time

import common as c
import numpy as np
import pink
import pinocchio as pin
import qpsolvers
from pink.limits import ConfigurationLimit, VelocityLimit
from pink.tasks import FrameTask, PostureTask


def main() -> None:
    args = c.parse_args("pink", ("--solver", dict(default="daqp",
                                                   help="qpsolvers backend (daqp, quadprog, "
                                                        "proxqp, osqp, ...)")))
    prob = c.problem(args.robot, args.seed)
    if args.solver not in qpsolvers.available_solvers:
        raise SystemExit(f"{args.solver} not in {qpsolvers.available_solvers}")

    model = pin.buildModelFromUrdf(str(prob.urdf))
    data = model.createData()
    idx = [model.joints[model.getJointId(name)].idx_q for name in prob.joint_names]
    assert model.nq == model.nv == len(idx), (model.nq, prob.joint_names)

    def to_pin(q_named: np.ndarray) -> np.ndarray:
        q = pin.neutral(model)
        q[idx] = q_named
        return q

    frame_id = model.getFrameId(prob.ee_frame)
    pin.framesForwardKinematics(model, data, to_pin(prob.q_target))
    T_target = pin.SE3(data.oMf[frame_id])

    configuration = pink.Configuration(model, data, to_pin(prob.q_start))
    frame_task = FrameTask(prob.ee_frame, position_cost=c.POSITION_WEIGHT,
                           orientation_cost=c.ORIENTATION_WEIGHT)
    frame_task.set_target(T_target)
    posture_task = PostureTask(cost=c.POSTURE_WEIGHT)
    posture_task.set_target(to_pin(prob.q_mid))
    tasks = [frame_task, posture_task]
    limits = [ConfigurationLimit(model, config_limit_gain=c.CONFIG_LIMIT_GAIN),
              VelocityLimit(model)]
    assert np.allclose(model.velocityLimit[idx], prob.velocity)

    solve_s, update_s, q_path = [], [], [configuration.q[idx].copy()]
    clock = time.perf_counter
    for tick in range(args.ticks):
        if args.moving:   # a new pose to reach every tick (prepared outside the timing)
            target = pin.SE3(T_target.rotation, c.moving_target(T_target.translation, tick,
                                                                args.ticks))
        t0 = clock()
        if args.moving:
            frame_task.set_target(target)
        v = pink.solve_ik(configuration, tasks, c.DT, solver=args.solver, damping=c.DAMPING,
                          limits=limits)
        t1 = clock()
        configuration.integrate_inplace(v, c.DT)   # q += v dt, then FK + Jacobians
        t2 = clock()
        solve_s.append(t1 - t0)
        update_s.append(t2 - t1)
        q_path.append(configuration.q[idx].copy())

    T = configuration.get_transform_frame_to_world(prob.ee_frame)
    c.report(args, peer="pink", version=md.version("pin-pink"), solve_s=solve_s,
             update_s=update_s,
             position_error=np.linalg.norm(T.translation - T_target.translation),
             orientation_error=c.rotation_angle(T.rotation.T @ T_target.rotation),
             target_position=T_target.translation, qp_solver=args.solver,
             q_path=q_path, prob=prob,
             settings=(f"FrameTask({prob.ee_frame!r}, position_cost={c.POSITION_WEIGHT}, "
                       f"orientation_cost={c.ORIENTATION_WEIGHT}, lm_damping=0, gain=1) + "
                       f"PostureTask(cost={c.POSTURE_WEIGHT}); limits=[ConfigurationLimit("
                       f"config_limit_gain={c.CONFIG_LIMIT_GAIN}), VelocityLimit(URDF)]; "
                       f"dt={c.DT}; damping={c.DAMPING}; solve_ik(solver={args.solver!r}); "
                       f"pin {pin.__version__}, qpsolvers {qpsolvers.__version__}, "
                       f"{args.solver} {c.qp_backend_version(args.solver)}; "
                       f"timed: pink.solve_ik only; urdf={prob.urdf.name}"))


if __name__ == "__main__":
    main()
