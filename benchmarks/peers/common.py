"""What the three tick scripts share: the CLI, the seeded problem, the statistics, the output.

Only numpy and the standard library, so it imports in every peer's venv. The problem is built
from the URDF text itself (joint names, limits, velocity limits in file order), so the seeded
target and start configurations are bit-identical across peers; each peer maps them onto its
own configuration vector by joint name.
"""
from __future__ import annotations

import argparse
import importlib.metadata as md
import json
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
URDF_DIR = HERE / "urdf"

DT = 1e-3                 # control period (s)
POSITION_WEIGHT = 1.0     # frame task, position
ORIENTATION_WEIGHT = 0.3  # frame task, orientation
POSTURE_WEIGHT = 1e-2     # posture task toward the middle of the limits
CONFIG_LIMIT_GAIN = 0.5   # pink's ConfigurationLimit default
DAMPING = 1e-12
START_OFFSET = 0.1        # start q = mid-limits + U(-0.1, 0.1) rad per joint (clipped inside)

ROBOTS = {
    # robot: (URDF for Pinocchio-based peers, URDF for MuJoCo, end-effector frame)
    "ur5": ("ur5.urdf", "ur5_mujoco.urdf", "ee_link"),
    "panda": ("panda.urdf", "panda_mujoco.urdf", "panda_hand"),
}


@dataclass
class Problem:
    robot: str
    urdf: Path
    urdf_mujoco: Path
    ee_frame: str
    joint_names: list[str]
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    q_target: np.ndarray   # FK of this is the frame task's target
    q_start: np.ndarray
    q_mid: np.ndarray      # posture target


def parse_args(peer: str, *extra) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=f"Time one differential-IK tick of {peer}.")
    parser.add_argument("--robot", choices=sorted(ROBOTS), default="ur5")
    parser.add_argument("--ticks", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true", help="print one JSON line only")
    parser.add_argument("--moving", action="store_true",
                        help="a new target every tick: the pose circling 2 cm (moving_target)")
    for flag, kwargs in extra:
        parser.add_argument(flag, **kwargs)
    return parser.parse_args()


def problem(robot: str, seed: int) -> Problem:
    urdf, urdf_mujoco, ee = ROBOTS[robot]
    root = ET.parse(URDF_DIR / urdf).getroot()
    names, lower, upper, velocity = [], [], [], []
    for joint in root.findall("joint"):
        if joint.get("type") in ("revolute", "prismatic"):
            limit = joint.find("limit")
            names.append(joint.get("name"))
            lower.append(float(limit.get("lower")))
            upper.append(float(limit.get("upper")))
            velocity.append(float(limit.get("velocity")))
    lower, upper, velocity = map(np.array, (lower, upper, velocity))
    rng = np.random.default_rng(seed)
    q_target = rng.uniform(lower, upper)
    q_mid = 0.5 * (lower + upper)
    q_start = np.clip(q_mid + rng.uniform(-START_OFFSET, START_OFFSET, len(names)),
                      lower, upper)
    return Problem(robot, URDF_DIR / urdf, URDF_DIR / urdf_mujoco, ee, names, lower, upper,
                   velocity, q_target, q_start, q_mid)


MOVING_RADIUS = 0.02   # the moving target circles this far about its pose (m), once per run


def moving_target(position: np.ndarray, tick: int, ticks: int) -> np.ndarray:
    """The target's position at `tick` of a run of `ticks`: one turn of a 2 cm circle in the
    world's x-y plane about `position` (the same numbers for every peer)."""
    angle = 2 * np.pi * tick / max(ticks, 1)
    return position + MOVING_RADIUS * np.array([np.cos(angle), np.sin(angle), 0.0])


def rotation_angle(R: np.ndarray) -> float:
    """Angle (rad) of a rotation matrix."""
    return float(np.arccos(np.clip(0.5 * (np.trace(R) - 1.0), -1.0, 1.0)))


def report(args, *, peer: str, version: str, solve_s: list[float], update_s: list[float],
           position_error: float, orientation_error: float, target_position: np.ndarray,
           qp_solver: str, settings: str, q_path: list[np.ndarray], prob: Problem) -> None:
    """Print the result; q_path is q (in `prob.joint_names` order) before every tick and after
    the last one."""
    q_path = np.asarray(q_path)
    speed_ratio = np.abs(np.diff(q_path, axis=0)) / (prob.velocity * DT)
    us = 1e6 * np.asarray(solve_s)
    out = {
        "peer": peer,
        "version": version,
        "robot": args.robot,
        "median_us": round(float(np.median(us)), 3),
        "mean_us": round(float(np.mean(us)), 3),
        "p95_us": round(float(np.percentile(us, 95)), 3),
        "final_position_error_m": float(position_error),
        "qp_solver": qp_solver,
        "settings": settings,
        # extras (not part of the agreed schema; ignore if unneeded)
        "ticks": args.ticks,
        "moving": bool(args.moving),
        "seed": args.seed,
        "nv": len(prob.joint_names),
        "min_us": round(float(np.min(us)), 3),
        "first_us": round(float(us[0]), 3),
        "update_median_us": round(float(np.median(1e6 * np.asarray(update_s))), 3),
        "final_orientation_error_rad": float(orientation_error),
        "target_position": [round(float(x), 9) for x in target_position],
        "max_speed_over_limit": round(float(speed_ratio.max()), 6),
        "within_limits": bool(np.all(q_path >= prob.lower - 1e-9)
                              and np.all(q_path <= prob.upper + 1e-9)),
    }
    if args.json:
        print(json.dumps(out))
    else:
        for key, value in out.items():
            print(f"{key:>28}: {value}")


def qp_backend_version(solver: str) -> str:
    """The installed version of a qpsolvers backend ("?" when its package is not found)."""
    dist = {"proxqp": "proxsuite"}.get(solver, solver)
    try:
        return md.version(dist)
    except md.PackageNotFoundError:
        return "?"
