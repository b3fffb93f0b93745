"""The `Robot`: a joint tree read from a URDF, its symbolic model, and numeric methods.

A facade: `optarm.robot.urdf` reads the tree, `optarm.symbolic` builds the model,
`optarm.robot.functions` holds the functions and their fast calls, `optarm.robot.cache` what
solvers build from the model.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Mapping, Sequence
from functools import cached_property

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from optarm._validate import as_vector
from optarm.compile import register_exportable
from optarm.errors import FrameNotFound, InputError
from optarm.robot.cache import BuildCache
from optarm.robot.functions import MODEL_FUNCTIONS, RNEA_DEFAULT, FunctionTable
from optarm.robot.urdf import is_urdf_text, read_mjcf, read_urdf
from optarm.symbolic import GRAVITY, Body, Frame, Joint, SymbolicModel

__all__ = ["Robot"]

_ZERO_WRENCH = np.zeros(6)


class Robot:
    """A serial arm (or tree) with its symbolic model and numeric kinematics and dynamics.

    Build one with `Robot.from_urdf` or `optarm.load_robot`. The CasADi model is built once,
    here; the numeric methods evaluate its functions through low-overhead buffers (not
    thread-safe: give each thread its own `Robot`).

    Attributes:
        name: robot name.
        nq, nv: number of joint coordinates and velocities (equal: one per independent moving
            joint; a ``<mimic>`` joint follows the joint it names and has no coordinate).
        joint_names, joint_types: per coordinate, in q order (URDF chain order).
        frame_names: every frame (links, joints, the base "universe").
        ee_frame: the default frame of `fk`, `jacobian`, ... and of the RNEA wrench.
        lower, upper, velocity_limit, effort_limit: (nq,) limits from the URDF.
        joints, bodies, frames: the joint tree as read (every moving joint, mimic ones too).
        mimic_joints: {name: `Mimic`} of the joints that follow another.
        symbolic: the `SymbolicModel`.
        functions: {name: casadi.Function}: the ee frame's "fk", "jacobian",
            "analytic_jacobian", "jdot_qdot", and "rnea", "gravity", "mass_matrix", "coriolis",
            "forward_dynamics", "energy".
        calls: the `FunctionTable` (evaluators and fast calls of every function).
        build_cache: what solvers built from the model (`optarm.robot.cache.built_once`).
        urdf_path: the robot file it was read from (URDF, xacro or MJCF; None for a string).
        urdf: the URDF text of the robot (a xacro expanded; None for MJCF and hand-built ones).
        mjcf_path: the MJCF file of a robot read by `from_mjcf` (else None).
    """

    def __init__(self, name: str, joints: Sequence[Joint], bodies: Sequence[Body],
                 frames: Sequence[Frame], ee_frame: str | None, pinocchio_model=None,
                 urdf_path: str | None = None, package_dirs: Sequence[str] = (),
                 urdf: str | None = None, mjcf_path: str | None = None):
        self.name = name
        self.joints = tuple(joints)
        self.bodies = tuple(bodies)
        self.frames = tuple(frames)
        self._frame_index = {f.name: i for i, f in enumerate(self.frames)}
        self.frame_names = [f.name for f in self.frames]
        if ee_frame is None:
            ee_frame = "ee_link" if "ee_link" in self._frame_index else self.frames[-1].name
        self.ee_frame = self.frame(ee_frame).name
        self.pinocchio_model = pinocchio_model
        self.urdf_path = urdf_path
        self.urdf = urdf
        self.mjcf_path = mjcf_path
        self.package_dirs = tuple(str(d) for d in package_dirs)
        try:
            self.symbolic = SymbolicModel(self.joints, self.frames)
        except ValueError as error:
            raise InputError(f"Robot {name!r}: {error}.") from None
        self.mimic_joints = {j.name: j.mimic for j in self.joints if j.mimic is not None}
        moving = [self.joints[k] for k in self.symbolic.coordinates]
        self.nq = self.nv = len(moving)
        self.joint_names = [j.name for j in moving]
        self.joint_types = [j.kind for j in moving]
        self.lower = np.array([j.lower for j in moving])
        self.upper = np.array([j.upper for j in moving])
        self.velocity_limit = np.array([j.velocity_limit for j in moving])
        self.effort_limit = np.array([j.effort_limit for j in moving])
        self.build_cache = BuildCache()
        self.calls = FunctionTable(self.symbolic, self.bodies, self.frame, name)
        self.functions: dict[str, ca.Function] = self.calls.functions
        self._call = self.calls.call

    @classmethod
    def from_urdf(cls, path: str | os.PathLike, ee_frame: str | None = None,
                  package_dirs: Sequence[str | os.PathLike] | None = None,
                  locked_joints: Sequence[str] = (), name: str | None = None,
                  xacro_args: Mapping[str, str] | None = None) -> Robot:
        """Read a robot from a URDF file, URDF text or a xacro file.

        Args:
            path: a ``.urdf`` file, URDF text (starting with "<"), or a ``.xacro`` file
                (expanded by the ``xacro`` package: ``pip install 'optarm[robots]'``).
            ee_frame: the end-effector frame; default "ee_link" when the URDF has it, else
                the last frame of the tree.
            package_dirs: folders in which ``package://`` mesh paths are resolved (meshes are
                only needed for visualization and collision models).
            locked_joints: joint names to fix at their neutral value (e.g. gripper fingers).
            name: robot name; default the URDF's.
            xacro_args: arguments of a ``.xacro`` file, {name: value} (``name:=value``).

        Raises:
            URDFError: the file is missing or malformed (the parser's reason in one line).
            UnsupportedJointError: a joint type other than revolute, continuous, prismatic or
                fixed (names the joint and its type).
            FrameNotFound: `ee_frame` is not a frame of the robot.
            MissingDependency: a ``.xacro`` file without the ``xacro`` package.
        """
        tree = read_urdf(path, locked_joints, xacro_args)
        source = None if is_urdf_text(path) else str(path)
        return cls(name or tree.name, tree.joints, tree.bodies, tree.frames, ee_frame,
                   pinocchio_model=tree.pinocchio_model, urdf_path=source,
                   package_dirs=package_dirs or (), urdf=tree.urdf)

    @classmethod
    def from_mjcf(cls, path: str | os.PathLike, ee_frame: str | None = None,
                  locked_joints: Sequence[str] = (), name: str | None = None) -> Robot:
        """Read a robot from a MuJoCo MJCF file (through Pinocchio's MJCF parser).

        Hinge and slide joints are the robot's revolute and prismatic joints, bodies and sites
        its frames (a site is a natural end-effector frame).

        Args:
            path: the MJCF (``.xml``) file.
            ee_frame: the end-effector frame (a body or site); default the last frame.
            locked_joints: joint names to fix at their neutral value.
            name: robot name; default the model's.

        Raises:
            URDFError: the file is missing or malformed (the parser's reason).
            UnsupportedJointError: a free, ball or other joint (names it).
            FrameNotFound: `ee_frame` is not a body or site of the model.
        """
        tree = read_mjcf(path, locked_joints)
        return cls(name or tree.name, tree.joints, tree.bodies, tree.frames, ee_frame,
                   pinocchio_model=tree.pinocchio_model, urdf_path=str(path),
                   mjcf_path=str(path))

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, nq={self.nq}, ee_frame={self.ee_frame!r})"

    # -- frames and functions ---------------------------------------------------------------

    def frame(self, frame: str | None = None) -> Frame:
        """The `Frame` of a name (None: the ee frame).

        Raises:
            FrameNotFound: the robot has no such frame (the message lists the valid ones).
        """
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
        return self.calls.frame_functions(frame)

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
        out = self._call("jacobian", frame)(q)
        return out if self.nv > 1 else out.reshape(6, 1)   # (one coordinate: a column)

    def analytic_jacobian(self, q: ArrayLike, frame: str | None = None) -> np.ndarray:
        """Analytic Jacobian: linear rows as `jacobian`, angular rows roll, pitch, yaw rates.

        Args:
            q: (nq,) joint positions.
            frame: frame name; default `ee_frame`.

        Returns:
            (6, nv) ``blockdiag(I, T⁻¹) @ J`` (singular at pitch = ±π/2).
        """
        out = self._call("analytic_jacobian", frame)(q)
        return out if self.nv > 1 else out.reshape(6, 1)   # (one coordinate: a column)

    def jdot_qdot(self, q: ArrayLike, qd: ArrayLike, frame: str | None = None) -> np.ndarray:
        """J̇·q̇ of a frame: its classical acceleration at q̈ = 0.

        Args:
            q: (nq,) joint positions.
            qd: (nv,) joint velocities.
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
            q: (nq,) joint positions [rad, m].
            qd: (nv,) joint velocities.
            qdd: (nv,) joint accelerations.
            gravity: (3,) gravity [m/s²], default (0, 0, −9.81).
            f_ee: (6,) force [N]; moment [N·m] the end effector exerts on the environment, at
                the ee frame origin, world axes; default zero.

        Returns:
            (nv,) joint torques [N·m or N].
        """
        if gravity is None and f_ee is None:
            return self._call(RNEA_DEFAULT)(q, qd, qdd)
        return self._call("rnea")(
            q, qd, qdd, GRAVITY if gravity is None else gravity,
            _ZERO_WRENCH if f_ee is None else f_ee)

    def gravity(self, q: ArrayLike) -> np.ndarray:
        """Gravity torques g(q) (nv,) under the default gravity."""
        return self._call("gravity")(q)

    def mass_matrix(self, q: ArrayLike) -> np.ndarray:
        """Joint-space inertia matrix M(q) (nv, nv), symmetric positive definite."""
        out = self._call("mass_matrix")(q)
        return out if self.nv > 1 else out.reshape(1, 1)   # (one coordinate: 1 x 1)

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
        return self.calls.batch(name, args, frame)

    # -- Pinocchio boundary -----------------------------------------------------------------

    def pinocchio_configuration(self, q: ArrayLike) -> np.ndarray:
        """Pinocchio's configuration vector for q (continuous joints as cos, sin)."""
        q = as_vector("q", q, self.nq, "Robot.pinocchio_configuration")
        model = self.pinocchio_model
        out = np.zeros(model.nq)
        for k, name in enumerate(self.joint_names):
            joint = model.joints[model.getJointId(name)]
            if self.joint_types[k] == "continuous":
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


def as_robot(value: object, where: str) -> Robot:
    """`value` if it is an `optarm.Robot`, else an `InputError` naming `where`.

    Args:
        value: the argument to check.
        where: the name of the calling function, for the message.

    Returns:
        `value`, unchanged.

    Raises:
        InputError: `value` is not an `optarm.Robot`.
    """
    if not isinstance(value, Robot):
        raise InputError(f"The 'robot' argument of {where} must be an optarm.Robot "
                         f"(optarm.load_robot or Robot.from_urdf). Got {value!r}.")
    return value


def model_function(robot: Robot, name: str) -> ca.Function:
    """The robot's model function `name` (an exportable of `optarm.codegen`)."""
    return robot.functions[name]


for _name in MODEL_FUNCTIONS:
    register_exportable(_name, functools.partial(model_function, name=_name))
