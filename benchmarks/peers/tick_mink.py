#!/usr/bin/env python3
"""One differential-IK tick of mink (on MuJoCo), timed over a closed loop.

Run with its own venv:
    MINK_VENV/bin/python benchmarks/peers/tick_mink.py --robot ur5 --ticks 300 --seed 0 --json

Problem (see common.py): FrameTask(ee body, position_cost=1, orientation_cost=0.3) toward the
FK of a seeded random configuration, PostureTask(cost=1e-2) toward the middle of the limits,
ConfigurationLimit(gain=0.5) + VelocityLimit (the URDF's velocities, passed by joint name:
MuJoCo keeps no velocity limits), dt = 1 ms, damping 1e-12.
The model is MuJoCo's import of a mesh-free URDF copy with fusestatic="false" (else the
end-effector body, hung on a fixed joint, is fused away).
Timed: the `mink.solve_ik(...)` call only; the kinematics refresh in
`configuration.integrate_inplace` (mj_integratePos + mj_kinematics + mj_comPos) is reported
apart (update_median_us).
"""
from __future__ import annotations

import importlib.metadata as md
import time

import common as c
import mink
import mujoco
import numpy as np
import qpsolvers


def main() -> None:
    args = c.parse_args("mink", ("--solver", dict(default="daqp",
                                                   help="qpsolvers backend (daqp, quadprog, "
                                                        "proxqp, ...)")))
    prob = c.problem(args.robot, args.seed)
    if args.solver not in qpsolvers.available_solvers:
        raise SystemExit(f"{args.solver} not in {qpsolvers.available_solvers}")

    model = mujoco.MjModel.from_xml_path(str(prob.urdf_mujoco))
    idx = [int(model.joint(name).qposadr[0]) for name in prob.joint_names]
    assert model.nq == model.nv == len(idx), (model.nq, prob.joint_names)
    assert np.allclose(model.jnt_range[[model.joint(n).id for n in prob.joint_names]],
                       np.c_[prob.lower, prob.upper])

    def to_mj(q_named: np.ndarray) -> np.ndarray:
        q = model.qpos0.copy()
        q[idx] = q_named
        return q

    target_config = mink.Configuration(model, to_mj(prob.q_target))
    T_target = target_config.get_transform_frame_to_world(prob.ee_frame, "body")

    configuration = mink.Configuration(model, to_mj(prob.q_start))
    frame_task = mink.FrameTask(prob.ee_frame, "body", position_cost=c.POSITION_WEIGHT,
                                orientation_cost=c.ORIENTATION_WEIGHT)
    frame_task.set_target(T_target)
    posture_task = mink.PostureTask(model, cost=c.POSTURE_WEIGHT)
    posture_task.set_target(to_mj(prob.q_mid))
    tasks = [frame_task, posture_task]
    limits = [mink.ConfigurationLimit(model, gain=c.CONFIG_LIMIT_GAIN),
              mink.VelocityLimit(model, dict(zip(prob.joint_names, prob.velocity, strict=True)))]

    solve_s, update_s, q_path = [], [], [configuration.q[idx].copy()]
    clock = time.perf_counter
    for tick in range(args.ticks):
        if args.moving:   # a new pose to reach every tick (prepared outside the timing)
            target = mink.SE3.from_rotation_and_translation(
                T_target.rotation(), c.moving_target(T_target.translation(), tick, args.ticks))
        t0 = clock()
        if args.moving:
            frame_task.set_target(target)
        v = mink.solve_ik(configuration, tasks, c.DT, solver=args.solver, damping=c.DAMPING,
                          limits=limits)
        t1 = clock()
        configuration.integrate_inplace(v, c.DT)   # q += v dt, then FK
        t2 = clock()
        solve_s.append(t1 - t0)
        update_s.append(t2 - t1)
        q_path.append(configuration.q[idx].copy())

    T = configuration.get_transform_frame_to_world(prob.ee_frame, "body")
    R, R_target = T.rotation().as_matrix(), T_target.rotation().as_matrix()
    c.report(args, peer="mink", version=md.version("mink"), solve_s=solve_s,
             update_s=update_s,
             position_error=np.linalg.norm(T.translation() - T_target.translation()),
             orientation_error=c.rotation_angle(R.T @ R_target),
             target_position=T_target.translation(), qp_solver=args.solver,
             q_path=q_path, prob=prob,
             settings=(f"FrameTask({prob.ee_frame!r}, 'body', position_cost="
                       f"{c.POSITION_WEIGHT}, orientation_cost={c.ORIENTATION_WEIGHT}, "
                       f"lm_damping=0, gain=1) + PostureTask(cost={c.POSTURE_WEIGHT}); "
                       f"limits=[ConfigurationLimit(gain={c.CONFIG_LIMIT_GAIN}), "
                       f"VelocityLimit(URDF velocities)]; dt={c.DT}; damping={c.DAMPING}; "
                       f"solve_ik(solver={args.solver!r}); mujoco {mujoco.__version__}, "
                       f"qpsolvers {qpsolvers.__version__}, {args.solver} "
                       f"{c.qp_backend_version(args.solver)}; timed: mink.solve_ik only; "
                       f"urdf={prob.urdf_mujoco.name}"))


if __name__ == "__main__":
    main()
