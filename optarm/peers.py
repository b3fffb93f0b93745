"""Peer IK solvers, run side by side with optarm's methods in studies and benchmarks.

Each peer is a factory ``make(robot, tolerance, budget) -> Peer``: a `Peer` solves
``peer(T_target, seed) -> (q, claimed)``, a configuration (the seed itself when the peer gives
up) and the peer's own verdict of success, and records its package version and the settings it
runs with (for the study's summary). Every peer runs with its authors' settings (the defaults of
its API, or its example's constants), the study's tolerance and time budget. Peers are optional
extras; a missing one raises `MissingDependency` naming what to install.

- ``tracik``: TRAC-IK (the ``pytracik`` wheel), the field's reference;
- ``pinocchio-dls``: the damped-least-squares loop of Pinocchio's inverse-kinematics example;
- ``pink``: pink's QP differential IK (``pin-pink``) iterated to convergence;
- ``rtb-lm``: roboticstoolbox-python's C++ Levenberg-Marquardt ``ik_LM``;
- ``analytic``: optarm's own closed form (`optarm.ik.analytic`), the branch nearest the seed
  (for arms whose axes decompose);
- ``eaik``: eaik's closed form (subproblem decomposition, C++), given optarm's joint axes and
  offsets at q = 0 (its ``HPRobot``: its URDF reader fails on some real descriptions), the
  branch nearest the seed, picked as for ``analytic``.
"""

from __future__ import annotations

import importlib.metadata
import re
import tempfile
import time
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from optarm.errors import MissingDependency, PeerError, SolverNotFound
from optarm.ik.analytic import all_solutions, chain, decomposition
from optarm.ik.seeding import nearest_equivalents

if TYPE_CHECKING:
    from optarm.robot import Robot

__all__ = ["PEERS", "Peer", "make_peer", "package_version", "nearest_branch"]

Solve = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, bool]]


@dataclass(frozen=True)
class Peer:
    """A peer IK solver set up for one robot.

    Attributes:
        name: its name in `PEERS`.
        package: the distribution it comes from (``pip install <package>``).
        version: that distribution's installed version.
        settings: what it runs with, as its API names them (for reports).
        solve: (T_target (4, 4), seed (nq,)) -> (q (nq,), its own verdict of success).
    """

    name: str
    package: str
    settings: dict[str, Any]
    solve: Solve = field(repr=False)
    version: str = ""

    def __post_init__(self) -> None:
        if not self.version:
            object.__setattr__(self, "version", package_version(self.package))

    def __call__(self, T_target: np.ndarray, seed: np.ndarray) -> tuple[np.ndarray, bool]:
        """Solve for `T_target` (4, 4) from `seed` (nq,): (q (nq,), its own verdict)."""
        return self.solve(T_target, seed)


def package_version(package: str) -> str:
    """The installed version of a distribution, or "unknown"."""
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def _frame_id(robot: Robot) -> int:
    return [i for i, f in enumerate(robot.pinocchio_model.frames) if f.name == robot.ee_frame][0]


def _urdf_of(robot: Robot, peer: str) -> str:
    """The robot's URDF text (peers that read URDF only refuse MJCF robots by name)."""
    if robot.urdf is None:
        raise PeerError(peer, robot.name, "it reads URDF only, and this robot has no URDF "
                        "(read from MJCF or built by hand)")
    return robot.urdf


def _to_optarm(robot: Robot, q_pin: np.ndarray) -> np.ndarray:
    model = robot.pinocchio_model
    out = np.empty(robot.nq)
    for k, name in enumerate(robot.joint_names):
        j = model.joints[model.getJointId(name)]
        out[k] = (np.arctan2(q_pin[j.idx_q + 1], q_pin[j.idx_q])
                  if robot.joint_types[k] == "continuous" else q_pin[j.idx_q])
    return out


IT_MAX, DT, DAMP = 1000, 1e-1, 1e-12
"""The constants of Pinocchio's IK example (examples/inverse-kinematics.py)."""


def pinocchio_dls(robot: Robot, tolerance: float, budget: float) -> Peer:
    """The loop of Pinocchio's IK example, on the ee frame: its constants, our tolerance.

    The example stops when ‖log6(ᵢM_d)‖ < eps; its own verdict here is that test with eps the
    study's per-axis tolerance (a stricter test than per axis). It knows no joint limits.
    """
    model = robot.pinocchio_model
    data = model.createData()
    fid = _frame_id(robot)

    def solve(T_target, seed):
        oMdes = pin.SE3(T_target[:3, :3], T_target[:3, 3])
        q = robot.pinocchio_configuration(seed)
        deadline = time.perf_counter() + budget
        success = False
        for _ in range(IT_MAX):
            pin.framesForwardKinematics(model, data, q)
            iMd = data.oMf[fid].actInv(oMdes)
            err = pin.log(iMd).vector
            if np.linalg.norm(err) < tolerance:
                success = True
                break
            if time.perf_counter() > deadline:
                break
            J = pin.computeFrameJacobian(model, data, q, fid)
            J = -pin.Jlog6(iMd.inverse()) @ J
            v = -J.T @ np.linalg.solve(J @ J.T + DAMP * np.eye(6), err)
            q = pin.integrate(model, q, v * DT)
        return _to_optarm(robot, q), success
    return Peer("pinocchio-dls", "pin", {"IT_MAX": IT_MAX, "DT": DT, "damp": DAMP,
                                         "eps": tolerance, "budget_s": budget}, solve)


TRACIK_SOLVE_TYPE = "Speed"
"""TRAC-IK's default solve type (return the first solution found)."""


def tracik(robot: Robot, tolerance: float, budget: float) -> Peer:
    """TRAC-IK on a copy of the URDF it can read; checks the joint limits it read.

    Its defaults: solve type "Speed"; timeout = the study's budget (TRAC-IK's default 5 ms on
    the TRAC-IK protocol), epsilon = the study's tolerance. Its own verdict: a solution returned.

    The copy works around its known quirks: a massless world link above the root, and no
    <safety_controller> tags (which make it read the limits wrongly).
    """
    try:
        from trac_ik import TracIK
    except ImportError:
        raise MissingDependency("pytracik", "peers", "The 'tracik' peer") from None
    text = re.sub(r"<safety_controller[^>]*/>", "", _urdf_of(robot, "tracik"))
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
    solver = TracIK(base, robot.ee_frame, str(path), timeout=budget, epsilon=tolerance,
                    solver_type=TRACIK_SOLVE_TYPE)
    lower, upper = solver.joint_limits
    if solver.dof != robot.nq or np.abs(lower - robot.lower).max() > 1e-6 \
            or np.abs(upper - robot.upper).max() > 1e-6:
        raise PeerError("tracik", robot.name, f"TRAC-IK read other joints or limits "
                        f"({solver.dof} joints, lower {lower}, upper {upper})")

    def solve(T_target, seed):
        q = solver.ik(T_target[:3, 3], T_target[:3, :3], seed_jnt_values=seed)
        return (seed.copy(), False) if q is None else (np.asarray(q, dtype=float), True)
    return Peer("tracik", "pytracik", {"solve_type": TRACIK_SOLVE_TYPE, "timeout_s": budget,
                                       "epsilon": tolerance}, solve)


PINK_DT, PINK_IT_MAX = 0.5, 500
"""Pink's step (s) and iteration cap when iterated to convergence."""


def pink(robot: Robot, tolerance: float, budget: float) -> Peer:
    """Pink's differential IK (a QP per step, joint limits included) iterated to convergence.

    Pink is a differential IK (one velocity per control step); here its steps are integrated
    until the task error is below the tolerance on every axis (its own verdict), the budget
    runs out or a step QP fails. The step QP: daqp when installed (else proxqp).
    """
    dt, it_max = PINK_DT, PINK_IT_MAX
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
        success = False
        for _ in range(it_max):
            if np.abs(task.compute_error(configuration)).max() < tolerance:
                success = True
                break
            if time.perf_counter() > deadline:
                break
            try:
                velocity = pk.solve_ik(configuration, [task], dt, solver=solver, damping=1e-12)
            except pk.exceptions.PinkError:  # infeasible step QP, or a limit left by
                break                        # rounding: stop where it is
            configuration.integrate_inplace(velocity, dt)
        return _to_optarm(robot, configuration.q), success
    return Peer("pink", "pin-pink", {"dt": dt, "it_max": it_max, "qp_solver": solver,
                                     "damping": 1e-12, "budget_s": budget}, solve)


RTB_ILIMIT, RTB_SLIMIT = 30, 100
"""``ik_LM``'s defaults: iterations per search, searches (random restarts)."""


def rtb_lm(robot: Robot, tolerance: float, budget: float) -> Peer:
    """roboticstoolbox-python's C++ Levenberg-Marquardt IK (``ets.ik_LM``) with joint limits.

    Its defaults (method "chan", k = 1, ilimit 30, slimit 100); ``tol`` bounds its residual
    E = ½eᵀe, so ½·tolerance²: ‖e‖ below the tolerance, hence every component (in any frame)
    too, and its own verdict (``solution.success``) never claims what the study's test refuses.
    It has no time budget.
    """
    try:
        import roboticstoolbox as rtb
    except ImportError:
        raise MissingDependency("roboticstoolbox-python", "peers", "The 'rtb-lm' peer") from None

    # its xacro step resolves every package:// mesh: hand it a copy without geometry
    root = ET.fromstring(_urdf_of(robot, "rtb-lm"))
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
        solution = ets.ik_LM(T_target, q0=seed, tol=0.5 * tolerance**2, joint_limits=True,
                             ilimit=RTB_ILIMIT, slimit=RTB_SLIMIT)
        if solution.success:
            return np.asarray(solution.q, dtype=float), True
        return seed.copy(), False
    return Peer("rtb-lm", "roboticstoolbox-python",
                {"method": "chan", "ilimit": RTB_ILIMIT, "slimit": RTB_SLIMIT,
                 "tol": 0.5 * tolerance**2, "joint_limits": True}, solve)


def nearest_branch(robot: Robot, branches: np.ndarray, seed: np.ndarray) -> np.ndarray | None:
    """The branch of `branches` (n, nq) nearest `seed` (nq,), inside the limits.

    Each branch is taken as its 2π-equivalent inside the limits nearest the seed; None when
    no branch has one inside.
    """
    near, ok = nearest_equivalents(robot, branches, np.broadcast_to(seed, branches.shape),
                                   robot.lower, robot.upper)
    near = near[ok]
    return near[np.argmin(np.linalg.norm(near - seed, axis=1))].copy() if len(near) else None


def analytic(robot: Robot, tolerance: float, budget: float) -> Peer:
    """The closed form of `ik.all_solutions`: the branch inside the limits nearest the seed.

    No branch inside the limits: the seed, and no claim of success.
    """
    found = decomposition(robot)
    if found.kind is None:
        raise PeerError("analytic", robot.name, str(found))

    def solve(T_target, seed):
        q = nearest_branch(robot, all_solutions(robot, T_target).q, seed)
        return (seed.copy(), False) if q is None else (q, True)
    return Peer("analytic", "optarm", {"class": str(found), "pick": "nearest the seed"}, solve)


def eaik(robot: Robot, tolerance: float, budget: float) -> Peer:
    """The eaik peer: every branch by eaik, the one inside the limits nearest the seed.

    ``HPRobot(H, P).IK``.

    H, P: the ee frame's joint axes and the offsets between their points at q = 0 from
    optarm's model (eaik's end frame keeps the world's orientation at q = 0, so the target's
    rotation is taken times the home rotation's transpose). Its least-squares answers
    (``is_LS``) are not solutions and are left out. No branch: the seed, no claim.
    """
    try:
        from eaik.IK_HP import HPRobot
    except ImportError:
        raise MissingDependency("eaik", "peers", "The 'eaik' peer") from None
    c = chain(robot)
    if c.reason:
        raise PeerError("eaik", robot.name, c.reason)
    offsets = [c.points[0], *np.diff(c.points, axis=0), c.home[:3, 3] - c.points[-1]]
    model = HPRobot(c.axes.copy(), np.array(offsets))
    family = str(model.getKinematicFamily())
    if not model.hasKnownDecomposition():
        raise PeerError("eaik", robot.name, f"eaik finds no decomposition ({family})")
    home_rotation = c.home[:3, :3].copy()
    columns = list(c.coordinates)

    def solve(T_target, seed):
        T = np.array(T_target, dtype=float)
        T[:3, :3] = T[:3, :3] @ home_rotation.T
        found = model.IK(T)
        exact = [q for q, least_squares in zip(found.Q, found.is_LS, strict=True)
                 if not least_squares]
        if not exact:
            return seed.copy(), False
        branches = np.tile(seed, (len(exact), 1))
        branches[:, columns] = exact
        q = nearest_branch(robot, branches, seed)
        return (seed.copy(), False) if q is None else (q, True)
    return Peer("eaik", "eaik", {"model": "HPRobot(H, P) of optarm's joint axes",
                                 "family": family, "pick": "nearest the seed"}, solve)


PEERS: dict[str, Callable[[Robot, float, float], Peer]] = {
    "tracik": tracik, "pinocchio-dls": pinocchio_dls, "pink": pink, "rtb-lm": rtb_lm,
    "analytic": analytic, "eaik": eaik,
}
"""Peer IK solvers by name."""


def make_peer(name: str, robot: Robot, tolerance: float, budget: float) -> Peer:
    """A peer set up for `robot`, with the study's per-axis tolerance and budget [s].

    Raises:
        SolverNotFound: no such peer (lists the known ones).
        MissingDependency: the peer's package is not installed.
        PeerError: the peer cannot be set up for this robot.
    """
    if name not in PEERS:
        raise SolverNotFound("peer", str(name), sorted(PEERS))
    return PEERS[name](robot, tolerance, budget)
