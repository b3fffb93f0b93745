"""Compose IK problems: two hands at once, a free yaw, a camera that looks at a point, a cone.

Each problem is a list of tasks (soft, weighted least squares) and constraints (hard rows
within their tolerances), solved by "qp" in one C call; each result is checked here against
the robot's forward kinematics, and the check's numbers are printed.

Run: ``python examples/07_composed_ik.py`` (Baxter comes from example-robot-data)
"""

from __future__ import annotations

import numpy as np

import optarm
from optarm import ik


def two_hands() -> str:
    """Both hands of Baxter at two poses: two independent 7-joint problems, one call."""
    robot = optarm.load_robot("baxter")
    q_true = robot.mid_limits.copy()
    for side, sign in (("left", 1), ("right", -1)):
        for joint, value in zip(("s0", "s1", "e0", "e1", "w0", "w1", "w2"),
                                (0.3, -0.5, -0.4, 1.2, 0.3, 0.8, 0.2), strict=True):
            q_true[robot.joint_names.index(f"{side}_{joint}")] = value * (
                sign if joint in ("s0", "e0", "w0", "w2") else 1)
    tasks = [ik.Pose(robot.fk(q_true, "left_gripper"), frame="left_gripper"),
             ik.Pose(robot.fk(q_true, "right_gripper"), frame="right_gripper",
                     weight=[1, 1, 1, 0.5, 0.5, 0.5])]
    res = ik.solve(robot, tasks, robot.mid_limits, method="qp")
    worst = max(np.abs(robot.fk(res.q, t.frame) - t.target).max() for t in tasks)
    head = robot.joint_names.index("head_pan")
    assert res.converged and worst < 1e-5 and res.q[head] == robot.mid_limits[head]
    return (f"two hands (Baxter, {robot.nq} joints): {res.status} in {res.iterations} "
            f"iterations, largest pose difference {worst:.1e}; the head kept its value")


def free_yaw() -> str:
    """A UR5 pose whose rotation about the target's z axis is free."""
    robot = optarm.load_robot("ur5")
    T = robot.fk(np.array([0.3, -1.1, 1.3, -0.4, 0.9, 0.2]))
    task = ik.Pose(T, tolerance=[0, 0, 0, 0, 0, np.inf])
    res = ik.solve(robot, task, np.array([0.3, -1.1, 1.3, -0.4, 0.9, 2.2]), method="qp")
    reached = robot.fk(res.q)
    axis_error = float(np.arccos(np.clip(reached[:3, 2] @ T[:3, 2], -1, 1)))
    yaw = float(res.task_errors[0][5])
    assert res.converged and np.abs(reached[:3, 3] - T[:3, 3]).max() < 1e-5
    assert axis_error < 1e-5 and abs(yaw) > 0.5
    return (f"free yaw (UR5): position and tool axis reached ({axis_error:.1e} rad), the yaw "
            f"left {yaw:.2f} rad from the target's")


def look_at() -> str:
    """A Panda hand at a point, its z axis looking at a target, a posture breaking ties."""
    robot = optarm.load_robot("panda")
    T = robot.fk(np.array([0.2, -0.4, 0.3, -2.0, 0.1, 1.8, 0.5]))
    point = T[:3, 3] + 0.4 * T[:3, 2]
    rest = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
    tasks = [ik.Position(T[:3, 3]), ik.LookAt(None, point), ik.Posture(rest, weight=1e-3)]
    res = ik.solve(robot, tasks, rest, method="qp")
    reached = robot.fk(res.q)
    sight = (point - reached[:3, 3]) / np.linalg.norm(point - reached[:3, 3])
    angle = float(np.arccos(np.clip(reached[:3, 2] @ sight, -1, 1)))
    assert res.converged and angle < 1e-4
    return f"look at (Panda): the hand's z axis {angle:.1e} rad off the line of sight"


def tool_down() -> str:
    """A UR5 position with the tool within 0.05 rad of straight down, a forearm height band."""
    robot = optarm.load_robot("ur5")
    constraints = [ik.Axis(None, [0, 0, 1], [0, 0, -1], tolerance=0.05),
                   ik.Position([0, 0, 0.5], "forearm_link", tolerance=[np.inf, np.inf, 0.15])]
    res = ik.solve(robot, ik.Position([0.45, 0.2, 0.25]), np.array([0.3, -1.1, 1.3, -0.4, 0.9,
                                                                     0.2]),
                   method="qp", constraints=constraints)
    tilt = float(np.arccos(-robot.fk(res.q)[2, 2]))
    height = float(robot.fk(res.q, "forearm_link")[2, 3])
    assert res.converged and tilt <= 0.05 + 1e-9 and 0.35 - 1e-9 <= height <= 0.65 + 1e-9
    return (f"tool down (UR5): tilt {tilt:.3f} rad (<= 0.05), forearm at {height:.3f} m "
            "(0.35..0.65)")


def main() -> None:
    """Solve and check the four problems."""
    for line in (two_hands(), free_yaw(), look_at(), tool_down()):
        print(line)


if __name__ == "__main__":
    main()
