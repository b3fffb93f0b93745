"""The `Robot`: a joint tree read from a URDF, its symbolic model, and numeric methods."""

from __future__ import annotations

import importlib.metadata
import os
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from functools import cached_property
from pathlib import Path

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from optarm import _native, codegen, dynamics
from optarm._evaluate import CheckedEvaluator, Evaluator, with_finite_flag
from optarm._validate import as_vector
from optarm.errors import (
    FrameNotFound,
    InputError,
    MissingDependency,
    RobotNotFound,
    UnsupportedJointError,
    URDFError,
)
from optarm.symbolic import Body, Frame, Joint, SymbolicModel, c_name

__all__ = ["Robot", "load_robot", "robot_names"]

URDF_DIR = Path(__file__).parent / "urdf"

# Robots shipped with optarm: name -> (URDF file, end-effector frame).
_SHIPPED = {"ur4": ("ur4.urdf", "ee_link"), "ur5": ("ur5.urdf", "ee_link")}

# Robots resolved from example-robot-data: name -> (URDF path inside its share folder,
# end-effector frame, joints locked at their neutral value (gripper fingers)).
_EXAMPLE_ROBOT_DATA = {
    "panda": ("robots/panda_description/urdf/panda.urdf", "panda_hand",
              ("panda_finger_joint1", "panda_finger_joint2")),
    "ur3": ("robots/ur_description/urdf/ur3_robot.urdf", "tool0", ()),
    "ur5_erd": ("robots/ur_description/urdf/ur5_robot.urdf", "tool0", ()),
    "ur10": ("robots/ur_description/urdf/ur10_robot.urdf", "tool0", ()),
    "z1": ("robots/z1_description/urdf/z1.urdf", "link06", ()),
    "kinova": ("robots/kinova_description/robots/kinova.urdf", "j2s6s200_end_effector", ()),
}

_ZERO_WRENCH = np.zeros(6)

_URDF_JOINT_TYPES = {"revolute", "continuous", "prismatic", "fixed"}

# Pinocchio joint models (by short name) -> optarm joint kind.
_PIN_KINDS = {
    **{f"JointModelR{a}": "revolute" for a in "XYZ"},
    "JointModelRevoluteUnaligned": "revolute",
    **{f"JointModelRUB{a}": "continuous" for a in "XYZ"},
    "JointModelRevoluteUnboundedUnaligned": "continuous",
    **{f"JointModelP{a}": "prismatic" for a in "XYZ"},
    "JointModelPrismaticUnaligned": "prismatic",
}


def robot_names() -> list[str]:
    """Names `load_robot` knows: the shipped ones, then those from example-robot-data."""
    return [*_SHIPPED, *_EXAMPLE_ROBOT_DATA]


def _example_robot_data_share() -> Path:
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        raise MissingDependency("example-robot-data", "robots", "This robot") from None
    return Path(str(dist.locate_file("cmeel.prefix/share")))


def load_robot(name: str) -> Robot:
    """Load a robot by name.

    Args:
        name: "ur4" or "ur5" (shipped with optarm), or one of the example-robot-data robots
            listed by `robot_names()` (needs ``pip install 'optarm[robots]'``).

    Returns:
        The robot, with its default end-effector frame.

    Raises:
        RobotNotFound: the name is unknown (the message lists the known names).
        MissingDependency: the robot comes from example-robot-data, which is not installed.
    """
    if name in _SHIPPED:
        file, ee = _SHIPPED[name]
        return Robot.from_urdf(URDF_DIR / file, ee_frame=ee, name=name)
    if name in _EXAMPLE_ROBOT_DATA:
        relative, ee, locked = _EXAMPLE_ROBOT_DATA[name]
        share = _example_robot_data_share()
        return Robot.from_urdf(
            share / "example-robot-data" / relative, ee_frame=ee, package_dirs=[share],
            locked_joints=locked, name=name,
        )
    raise RobotNotFound(name, robot_names(), " Or load any URDF with optarm.Robot.from_urdf(path).")


def _check_urdf_text(path: str, text: str) -> None:
    """Reject malformed XML and unsupported joint types with the joint's name."""
    try:
        root = ET.fromstring(text)
    except ET.ParseError as error:
        line, column = error.position
        raise URDFError(path, f"malformed XML at line {line}, column {column}") from None
    if root.tag != "robot":
        raise URDFError(path, f"the root element is <{root.tag}>, expected <robot>")
    for joint in root.findall("joint"):
        kind = joint.get("type", "")
        if kind not in _URDF_JOINT_TYPES:
            raise UnsupportedJointError(path, joint.get("name", "?"), kind)


def _read_tree(model, path: str) -> tuple[list[Joint], list[Body], list[Frame]]:
    """Joints, bodies and frames of a Pinocchio model, in optarm's terms."""
    import pinocchio as pin

    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    joints, bodies = [], []
    for i in range(1, model.njoints):
        short = model.joints[i].shortname()
        kind = _PIN_KINDS.get(short)
        if kind is None or model.joints[i].nv != 1:
            raise UnsupportedJointError(path, model.names[i], short.removeprefix("JointModel"))
        S = np.array(data.joints[i].S).reshape(6)
        axis = S[0:3] if kind == "prismatic" else S[3:6]
        placement = model.jointPlacements[i]
        iq, iv = model.joints[i].idx_q, model.joints[i].idx_v
        if kind == "continuous":
            lower, upper = -np.inf, np.inf
        else:
            lower = float(model.lowerPositionLimit[iq])
            upper = float(model.upperPositionLimit[iq])
        joints.append(Joint(
            name=model.names[i], kind=kind, parent=model.parents[i] - 1,
            rotation=np.array(placement.rotation), translation=np.array(placement.translation),
            axis=axis / np.linalg.norm(axis), lower=lower, upper=upper,
            velocity_limit=float(model.velocityLimit[iv]),
            effort_limit=float(model.effortLimit[iv]),
        ))
        inertia = model.inertias[i]
        bodies.append(Body(mass=float(inertia.mass), com=np.array(inertia.lever),
                           inertia=np.array(inertia.inertia)))
    frames, seen = [], set()
    # Body frames first, so that a link wins over a joint of the same name.
    ordered = sorted(model.frames, key=lambda f: f.type != pin.FrameType.BODY)
    for f in ordered:
        if f.name in seen:
            continue
        seen.add(f.name)
        frames.append(Frame(name=f.name, joint=int(f.parentJoint) - 1,
                            rotation=np.array(f.placement.rotation),
                            translation=np.array(f.placement.translation)))
    index = {f.name: i for i, f in enumerate(model.frames)}
    frames.sort(key=lambda f: index[f.name])
    return joints, bodies, frames


class Robot:
    """A serial arm (or tree) with its symbolic model and numeric kinematics and dynamics.

    Build one with `Robot.from_urdf` or `optarm.load_robot`. The CasADi model is built once,
    here; the numeric methods evaluate its functions through low-overhead buffers (not
    thread-safe: give each thread its own `Robot`).

    Attributes:
        name: robot name.
        nq, nv: number of joint coordinates and velocities (equal: one per moving joint).
        joint_names, joint_types: per moving joint, in q order (URDF chain order).
        frame_names: every frame (links, joints, the base "universe").
        ee_frame: the default frame of `fk`, `jacobian`, ... and of the RNEA wrench.
        lower, upper, velocity_limit, effort_limit: (nq,) limits from the URDF.
        joints, bodies, frames: the joint tree as read.
        functions: {name: casadi.Function}: the ee frame's "fk", "jacobian",
            "analytic_jacobian", "jdot_qdot", and "rnea", "gravity", "mass_matrix", "coriolis",
            "forward_dynamics", "energy".
        urdf_path: where the URDF was read from (None when built from a string).
    """

    def __init__(self, name: str, joints: Sequence[Joint], bodies: Sequence[Body],
                 frames: Sequence[Frame], ee_frame: str | None, pinocchio_model=None,
                 urdf_path: str | None = None, package_dirs: Sequence[str] = ()):
        self.name = name
        self.joints = tuple(joints)
        self.bodies = tuple(bodies)
        self.frames = tuple(frames)
        self._frame_index = {f.name: i for i, f in enumerate(self.frames)}
        self.frame_names = [f.name for f in self.frames]
        if ee_frame is None:
            ee_frame = "ee_link" if "ee_link" in self._frame_index else self.frames[-1].name
        self._frame(ee_frame)
        self.ee_frame = ee_frame
        self.pinocchio_model = pinocchio_model
        self.urdf_path = urdf_path
        self.package_dirs = tuple(str(d) for d in package_dirs)
        self.nq = self.nv = len(self.joints)
        self.joint_names = [j.name for j in self.joints]
        self.joint_types = [j.kind for j in self.joints]
        self.lower = np.array([j.lower for j in self.joints])
        self.upper = np.array([j.upper for j in self.joints])
        self.velocity_limit = np.array([j.velocity_limit for j in self.joints])
        self.effort_limit = np.array([j.effort_limit for j in self.joints])
        self.symbolic = SymbolicModel(self.joints, self.frames)
        self._frame_functions: dict[str, dict[str, ca.Function]] = {}
        self._evaluators: dict[tuple[str, str | None], CheckedEvaluator] = {}
        self._cache: dict[tuple, object] = {}
        self._calls: dict[tuple[str, str | None], object] = {}
        self._plain: dict[tuple[str, str | None], ca.Function] = {}
        ee = self.frames[self._frame_index[ee_frame]]
        self.functions: dict[str, ca.Function] = {
            **self.frame_functions(ee_frame),
            **dynamics.dynamics_functions(self.symbolic, list(self.bodies), ee),
        }

    @classmethod
    def from_urdf(cls, path: str | os.PathLike, ee_frame: str | None = None,
                  package_dirs: Sequence[str | os.PathLike] | None = None,
                  locked_joints: Sequence[str] = (), name: str | None = None) -> Robot:
        """Read a robot from a URDF file.

        Args:
            path: the URDF file.
            ee_frame: the end-effector frame; default "ee_link" when the URDF has it, else
                the last frame of the tree.
            package_dirs: folders in which ``package://`` mesh paths are resolved (meshes are
                only needed for visualization).
            locked_joints: joint names to fix at their neutral value (e.g. gripper fingers).
            name: robot name; default the URDF's.

        Raises:
            URDFError: the file is missing or malformed.
            UnsupportedJointError: a joint type other than revolute, continuous, prismatic or
                fixed (names the joint and its type).
            FrameNotFound: `ee_frame` is not a frame of the robot.
        """
        import pinocchio as pin

        path = str(path)
        if not os.path.isfile(path):
            raise URDFError(path, "no such file")
        try:
            text = Path(path).read_text()
        except (OSError, UnicodeDecodeError) as error:
            raise URDFError(path, str(error)) from None
        _check_urdf_text(path, text)
        try:
            model = pin.buildModelFromXML(text)
        except Exception as error:  # Pinocchio raises bare RuntimeError/ValueError
            raise URDFError(path, f"the URDF parser refused it: {error}") from None
        if locked_joints:
            unknown = [j for j in locked_joints if not model.existJointName(j)]
            if unknown:
                raise URDFError(path, f"cannot lock unknown joints {unknown}")
            ids = [model.getJointId(j) for j in locked_joints]
            model = pin.buildReducedModel(model, ids, pin.neutral(model))
        if model.nv == 0:
            raise URDFError(path, "the robot has no moving joint")
        joints, bodies, frames = _read_tree(model, path)
        return cls(name or model.name, joints, bodies, frames, ee_frame, pinocchio_model=model,
                   urdf_path=path, package_dirs=package_dirs or ())

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, nq={self.nq}, ee_frame={self.ee_frame!r})"

    # -- frames and functions ---------------------------------------------------------------

    def _frame(self, frame: str | None) -> Frame:
        name = self.ee_frame if frame is None else frame
        index = self._frame_index.get(name) if isinstance(name, str) else None
        if index is None:
            raise FrameNotFound(str(name), self.frame_names)
        return self.frames[index]

    def frame_functions(self, frame: str | None = None) -> dict[str, ca.Function]:
        """The kinematic CasADi functions of a frame (built once per frame, then cached).

        Returns:
            {"fk", "jacobian", "analytic_jacobian", "jdot_qdot"}; for frames other than the
            ee frame the function names carry the frame's name (``fk_<frame>``).
        """
        f = self._frame(frame)
        if f.name not in self._frame_functions:
            suffix = "" if f.name == self.ee_frame else "_" + c_name(f.name)
            self._frame_functions[f.name] = self.symbolic.frame_functions(f, suffix)
        return self._frame_functions[f.name]

    def cached(self, key: tuple, build):
        """The object cached under `key`, built by ``build()`` on first use.

        Solvers keep what they build from the symbolic model here (step functions, NLPs), so
        that it is built once per robot and reused by every call.
        """
        if key not in self._cache:
            self._cache[key] = build()
        return self._cache[key]

    def _call(self, kind: str, frame: str | None = None):
        """The fastest call of a function, looked up once per (function, frame).

        A compiled Python extension (`optarm._native`) when it can be built: NumPy float64
        vectors of the right lengths with finite entries go straight to the C code; anything
        else falls back to the validating evaluator, which converts, or raises the error that
        names the argument.
        """
        call = self._calls.get((kind, frame))
        if call is None:
            checked = self._evaluator(kind, frame).fast
            native = _native.extension(self._plain[kind, frame])
            if native is None:
                call = checked
            elif self._plain[kind, frame].n_in() == 1:
                def call(q, _native=native, _checked=checked):
                    out = _native(q)
                    return _checked(q) if out is NotImplemented else out
            else:
                def call(*args, _native=native, _checked=checked):
                    out = _native(*args)
                    return _checked(*args) if out is NotImplemented else out
            self._calls[kind, frame] = call
        return call

    def _evaluator(self, kind: str, frame: str | None) -> CheckedEvaluator:
        """The evaluator of a function (compiled to C when a compiler is available)."""
        key = (kind, frame)
        evaluator = self._evaluators.get(key)
        if evaluator is None:  # built once per function and frame
            if kind in ("fk", "jacobian", "analytic_jacobian", "jdot_qdot"):
                function = self.frame_functions(frame)[kind]
            elif kind == "rnea_default":  # the common call: default gravity, no ee wrench
                rnea = self.functions["rnea"]
                q, qd, qdd = (ca.SX.sym(n, self.nq) for n in ("q", "qd", "qdd"))
                function = ca.Function(
                    "rnea_default", [q, qd, qdd],
                    [rnea(q, qd, qdd, ca.DM(dynamics.GRAVITY), ca.DM.zeros(6))],
                    ["q", "qd", "qdd"], ["tau"])
            else:
                function = self.functions[kind]
            self._plain[key] = function
            function = codegen.fast(with_finite_flag(function))
            where = f"Robot.{kind.removesuffix('_default')}"
            evaluator = self._evaluators[key] = CheckedEvaluator(function, where)
        return evaluator

    # -- kinematics ---------------------------------------------------------------------------

    def fk(self, q: ArrayLike, frame: str | None = None) -> np.ndarray:
        """Pose of a frame in the world.

        Args:
            q: (nq,) joint positions [rad, m].
            frame: frame name; default `ee_frame`.

        Returns:
            (4, 4) homogeneous transform T_world_frame.
        """
        return self._call("fk", frame)(q)

    def jacobian(self, q: ArrayLike, frame: str | None = None) -> np.ndarray:
        """Geometric Jacobian of a frame: rows [linear; angular], world axes, frame origin.

        Args:
            q: (nq,) joint positions.
            frame: frame name; default `ee_frame`.

        Returns:
            (6, nv) Jacobian, the same numbers as Pinocchio's LOCAL_WORLD_ALIGNED frame Jacobian.
        """
        return self._call("jacobian", frame)(q)

    def analytic_jacobian(self, q: ArrayLike, frame: str | None = None) -> np.ndarray:
        """Analytic Jacobian: linear rows as `jacobian`, angular rows roll, pitch, yaw rates.

        Args:
            q: (nq,) joint positions.
            frame: frame name; default `ee_frame`.

        Returns:
            (6, nv) ``blockdiag(I, T⁻¹) @ J`` (singular at pitch = ±π/2).
        """
        return self._call("analytic_jacobian", frame)(q)

    def jdot_qdot(self, q: ArrayLike, qd: ArrayLike, frame: str | None = None) -> np.ndarray:
        """J̇·q̇ of a frame: its classical acceleration at q̈ = 0.

        Args:
            q: (nq,) joint positions; qd: (nv,) joint velocities.
            frame: frame name; default `ee_frame`.

        Returns:
            (6,) [linear; angular] acceleration, world axes.
        """
        return self._call("jdot_qdot", frame)(q, qd)

    # -- dynamics -----------------------------------------------------------------------------

    def rnea(self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike,
             gravity: ArrayLike | None = None, f_ee: ArrayLike | None = None) -> np.ndarray:
        """Inverse dynamics τ = M q̈ + c + g (+ Jᵀ f_ee) by the recursive Newton-Euler algorithm.

        Args:
            q, qd, qdd: (nv,) joint positions, velocities, accelerations.
            gravity: (3,) gravity [m/s²], default (0, 0, −9.81).
            f_ee: (6,) force [N]; moment [N·m] the end effector exerts on the environment, at
                the ee frame origin, world axes; default zero.

        Returns:
            (nv,) joint torques [N·m or N].
        """
        if gravity is None and f_ee is None:
            return self._call("rnea_default")(q, qd, qdd)
        return self._call("rnea")(
            q, qd, qdd, dynamics.GRAVITY if gravity is None else gravity,
            _ZERO_WRENCH if f_ee is None else f_ee)

    def gravity(self, q: ArrayLike) -> np.ndarray:
        """Gravity torques g(q) (nv,) under the default gravity."""
        return self._call("gravity")(q)

    def mass_matrix(self, q: ArrayLike) -> np.ndarray:
        """Joint-space inertia matrix M(q) (nv, nv), symmetric positive definite."""
        return self._call("mass_matrix")(q)

    def coriolis(self, q: ArrayLike, qd: ArrayLike) -> np.ndarray:
        """Coriolis and centrifugal torques c(q, q̇) (nv,), gravity excluded."""
        return self._call("coriolis")(q, qd)

    def forward_dynamics(self, q: ArrayLike, qd: ArrayLike, tau: ArrayLike) -> np.ndarray:
        """Joint accelerations q̈ = M⁻¹(τ − c − g) (nv,) under the default gravity."""
        return self._call("forward_dynamics")(q, qd, tau)

    def energy(self, q: ArrayLike, qd: ArrayLike) -> tuple[float, float]:
        """Kinetic and potential energy [J] (potential zero at the world origin's height)."""
        kinetic, potential = self._call("energy")(q, qd)
        return float(kinetic[0]), float(potential[0])

    # -- batches ---------------------------------------------------------------------------

    BATCH = 256
    """Calls per evaluation of the batched (mapped) functions."""

    def batch(self, name: str, *args: ArrayLike, frame: str | None = None) -> np.ndarray:
        """Evaluate one function over N inputs at once (a `casadi.Function.map`, compiled).

        Args:
            name: "fk", "jacobian", "analytic_jacobian", "jdot_qdot", "rnea", "gravity",
                "mass_matrix", "coriolis", "forward_dynamics".
            *args: one (N, size) array per input of the function, e.g. ``qs`` (N, nq) for
                "fk", ``(qs, qds, qdds)`` for "rnea" (gravity and f_ee take their defaults).
            frame: for kinematic functions, the frame (default the ee frame).

        Returns:
            (N, ...) stacked outputs: (N, 4, 4) for "fk", (N, 6, nv) for "jacobian", (N, nv)
            for torques.
        """
        from optarm._validate import as_batch

        kinematic = name in ("fk", "jacobian", "analytic_jacobian", "jdot_qdot")
        if not kinematic and name not in ("rnea", "gravity", "mass_matrix", "coriolis",
                                          "forward_dynamics"):
            raise InputError(f"Robot.batch cannot evaluate '{name}'.")
        where = f"Robot.batch('{name}')"
        ev = self._batch_evaluator(name, frame if kinematic else None)
        n_user = len(ev.function.name_in()) - (2 if name == "rnea" else 0)
        if len(args) != n_user:
            raise InputError(f"{where} takes {n_user} arrays "
                             f"({', '.join(ev.function.name_in()[:n_user])}). Got {len(args)}.")
        arrays = [as_batch(n, a, ev.inputs[i].shape[0], where)
                  for i, (n, a) in enumerate(zip(ev.function.name_in(), args))]
        count = len(arrays[0])
        if any(len(a) != count for a in arrays):
            raise InputError(f"The arrays of {where} must have the same number of rows.")
        if name == "rnea":
            ev.inputs[3][...] = dynamics.GRAVITY[:, None]
            ev.inputs[4][...] = 0.0
        rows, cols = ev.function.size_out(0)
        per_call = cols // self.BATCH
        out = np.empty((count, rows, per_call))
        for start in range(0, count, self.BATCH):
            chunk = [a[start:start + self.BATCH] for a in arrays]
            k = len(chunk[0])
            for storage, part in zip(ev.inputs, chunk):
                storage[:, :k] = part.T
                storage[:, k:] = part[-1:].T  # padding: repeat the last row
            ev.evaluate()
            out[start:start + k] = ev.outputs[0].reshape(rows, self.BATCH, per_call)[:, :k] \
                .transpose(1, 0, 2)
        return out[:, :, 0] if per_call == 1 else out

    def _batch_evaluator(self, name: str, frame: str | None):
        def build():
            if name in ("fk", "jacobian", "analytic_jacobian", "jdot_qdot"):
                f = self.frame_functions(frame)[name]
            else:
                f = self.functions[name]
            mapped = f.map(f"{f.name()}_batch{self.BATCH}", "serial", self.BATCH, [], [], {})
            return Evaluator(codegen.fast(mapped))
        return self.cached(("batch", name, frame), build)

    # -- Pinocchio boundary -----------------------------------------------------------------

    def pinocchio_configuration(self, q: ArrayLike) -> np.ndarray:
        """Pinocchio's configuration vector for q (continuous joints as cos, sin)."""
        q = as_vector("q", q, self.nq, "Robot.pinocchio_configuration")
        model = self.pinocchio_model
        out = np.zeros(model.nq)
        for k in range(self.nq):
            joint = model.joints[k + 1]
            if self.joints[k].kind == "continuous":
                out[joint.idx_q:joint.idx_q + 2] = np.cos(q[k]), np.sin(q[k])
            else:
                out[joint.idx_q] = q[k]
        return out

    @cached_property
    def mid_limits(self) -> np.ndarray:
        """(nq,) middle of the joint range (0 for continuous joints)."""
        finite = np.isfinite(self.lower) & np.isfinite(self.upper)
        return np.where(finite, 0.5 * (np.where(finite, self.lower, 0)
                                       + np.where(finite, self.upper, 0)), 0.0)
