"""Peer IK solvers, run side by side with optarm's methods in studies and benchmarks.

Each peer is a factory ``make(robot, tolerance, budget) -> solve(T_target, seed) -> q`` that
returns a configuration (the seed itself when the peer gives up). Peers are optional
extras; a missing one raises `MissingDependency` naming what to install.

- ``tracik``: TRAC-IK (the ``pytracik`` wheel), the field's reference;
- ``pinocchio-dls``: the damped-least-squares loop of Pinocchio's inverse-kinematics example;
- ``pink``: pink's QP differential IK (``pin-pink``) iterated to convergence;
- ``rtb-lm``: roboticstoolbox-python's C++ Levenberg-Marquardt ``ik_LM``.
"""

from __future__ import annotations

import re
import tempfile
import time
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from optarm.errors import MissingDependency, PeerError, SolverNotFound

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["PEERS", "make_peer"]

Solve = Callable[[np.ndarray, np.ndarray], np.ndarray]


def _frame_id(robot: Robot) -> int:
    return [i for i, f in enumerate(robot.pinocchio_model.frames) if f.name == robot.ee_frame][0]


def _to_optarm(robot: Robot, q_pin: np.ndarray) -> np.ndarray:
    model = robot.pinocchio_model
    out = np.empty(robot.nq)
    for k in range(robot.nq):
        j = model.joints[k + 1]
        out[k] = (np.arctan2(q_pin[j.idx_q + 1], q_pin[j.idx_q])
                  if robot.joint_types[k] == "continuous" else q_pin[j.idx_q])
    return out


def pinocchio_dls(robot: Robot, tolerance: float, budget: float, it_max: int = 1000,
                  dt: float = 1e-1, damp: float = 1e-12) -> Solve:
    """The loop of Pinocchio's IK example (examples/inverse-kinematics.py), on the ee frame."""
    model = robot.pinocchio_model
    data = model.createData()
    fid = _frame_id(robot)

    def solve(T_target, seed):
        oMdes = pin.SE3(T_target[:3, :3], T_target[:3, 3])
        q = robot.pinocchio_configuration(seed)
        deadline = time.perf_counter() + budget
        for _ in range(it_max):
            pin.framesForwardKinematics(model, data, q)
            iMd = data.oMf[fid].actInv(oMdes)
            err = pin.log(iMd).vector
            if np.linalg.norm(err) < tolerance or time.perf_counter() > deadline:
                break
            J = pin.computeFrameJacobian(model, data, q, fid)
            J = -pin.Jlog6(iMd.inverse()) @ J
            v = -J.T @ np.linalg.solve(J @ J.T + damp * np.eye(6), err)
            q = pin.integrate(model, q, v * dt)
        return _to_optarm(robot, q)
    return solve


def tracik(robot: Robot, tolerance: float, budget: float) -> Solve:
    """TRAC-IK on a copy of the URDF it can read; checks the joint limits it read.

    The copy works around its known quirks: a massless world link above the root, and no
    <safety_controller> tags (which make it read the limits wrongly).
    """
    try:
        from trac_ik import TracIK
    except ImportError:
        raise MissingDependency("pytracik", "peers", "The 'tracik' peer") from None
    text = Path(robot.urdf_path).read_text()
    text = re.sub(r"<safety_controller[^>]*/>", "", text)
    root = re.search(r'<link\s+name="([^"]+)"', text).group(1)
    base = root
    if root != "world":
        text = text.replace("</robot>", '<link name="optarm_world"/><joint name="optarm_world_'
                            f'fixed" type="fixed"><parent link="optarm_world"/><child link='
                            f'"{root}"/></joint></robot>')
        base = "optarm_world"
    folder = Path(tempfile.mkdtemp(prefix="optarm_tracik_"))
    path = folder / f"{robot.name}.urdf"
    path.write_text(text)
    solver = TracIK(base, robot.ee_frame, str(path), timeout=budget, epsilon=tolerance)
    lower, upper = solver.joint_limits
    if solver.dof != robot.nq or np.abs(lower - robot.lower).max() > 1e-6 \
            or np.abs(upper - robot.upper).max() > 1e-6:
        raise PeerError("tracik", robot.name, f"TRAC-IK read other joints or limits "
                        f"({solver.dof} joints, lower {lower}, upper {upper})")

    def solve(T_target, seed):
        q = solver.ik(T_target[:3, 3], T_target[:3, :3], seed_jnt_values=seed)
        return seed.copy() if q is None else np.asarray(q, dtype=float)
    return solve


def pink(robot: Robot, tolerance: float, budget: float, dt: float = 0.5,
         it_max: int = 500) -> Solve:
    """Pink's differential IK (a QP per step, joint limits included) iterated to convergence."""
    try:
        import pink as pk
        import pink.exceptions
        from pink.tasks import FrameTask
    except ImportError:
        raise MissingDependency("pin-pink", "peers", "The 'pink' peer") from None
    import qpsolvers

    model = robot.pinocchio_model
    data = model.createData()
    task = FrameTask(robot.ee_frame, position_cost=1.0, orientation_cost=1.0)
    solver = "daqp" if "daqp" in qpsolvers.available_solvers else "proxqp"

    def solve(T_target, seed):
        configuration = pk.Configuration(model, data, robot.pinocchio_configuration(seed))
        task.set_target(pin.SE3(T_target[:3, :3], T_target[:3, 3]))
        deadline = time.perf_counter() + budget
        for _ in range(it_max):
            if np.abs(task.compute_error(configuration)).max() < tolerance \
                    or time.perf_counter() > deadline:
                break
            try:
                velocity = pk.solve_ik(configuration, [task], dt, solver=solver, damping=1e-12)
            except pk.exceptions.PinkError:  # infeasible step QP, or a limit left by
                break                        # rounding: stop where it is
            configuration.integrate_inplace(velocity, dt)
        return _to_optarm(robot, configuration.q)
    return solve


def rtb_lm(robot: Robot, tolerance: float, budget: float) -> Solve:
    """roboticstoolbox-python's C++ Levenberg-Marquardt IK with joint limits."""
    try:
        import roboticstoolbox as rtb
    except ImportError:
        raise MissingDependency("roboticstoolbox-python", "peers", "The 'rtb-lm' peer") from None

    # its xacro step resolves every package:// mesh: hand it a copy without geometry
    root = ET.parse(robot.urdf_path).getroot()
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                link.remove(element)
    path = Path(tempfile.mkdtemp(prefix="optarm_rtb_")) / f"{robot.name}.urdf"
    ET.ElementTree(root).write(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        model = rtb.Robot.URDF(str(path))
    ets = model.ets(end=robot.ee_frame)
    if ets.n != robot.nq:
        raise PeerError("rtb-lm", robot.name, f"rtb found {ets.n} joints instead of {robot.nq}")

    def solve(T_target, seed):
        solution = ets.ik_LM(T_target, q0=seed, tol=tolerance**2, joint_limits=True,
                             ilimit=100, slimit=50)
        return np.asarray(solution.q, dtype=float) if solution.success else seed.copy()
    return solve


PEERS: dict[str, Callable[..., Solve]] = {
    "tracik": tracik, "pinocchio-dls": pinocchio_dls, "pink": pink, "rtb-lm": rtb_lm,
}
"""Peer IK solvers by name."""


def make_peer(name: str, robot: Robot, tolerance: float, budget: float) -> Solve:
    """A peer's solve function for `robot`.

    Raises:
        SolverNotFound: no such peer (lists the known ones).
        MissingDependency: the peer's package is not installed.
        PeerError: the peer cannot be set up for this robot.
    """
    if name not in PEERS:
        raise SolverNotFound("peer", str(name), sorted(PEERS))
    return PEERS[name](robot, tolerance, budget)
