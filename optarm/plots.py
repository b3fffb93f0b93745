"""Plots (matplotlib, Agg backend, PNG): what the lab plots, for any result of optarm.

Every function takes a result and a path, writes one PNG and returns its path.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from optarm.errors import MissingDependency

__all__ = ["ik_convergence", "joint_trajectories", "line_tracking", "simulation",
           "quintic_vs_ruckig", "joint_path", "study_summary", "servo", "receding_horizon",
           "receding_horizons", "pyplot", "save"]


def pyplot():
    """Matplotlib's pyplot on the Agg backend.

    Raises:
        MissingDependency: matplotlib is not installed (names the 'plot' extra).
    """
    try:
        import matplotlib
    except ImportError:
        raise MissingDependency("matplotlib", "plot", "Plotting") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig, path) -> Path:
    """Write `fig` as a PNG at `path` (folders created), close it, return the path.

    Args:
        fig: the Matplotlib figure.
        path: the PNG file to write (110 dpi).

    Returns:
        `path` as a `Path`.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    pyplot().close(fig)
    return path


def _label_xyz(ax) -> None:
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")


def ik_convergence(result, path, title: str = "") -> Path:
    """The lab's IK plots: task-error and gradient norms per iteration (semilog).

    Args:
        result: an `ik.IKResult` (its ``errors`` and ``gradients`` per iteration).
        path: the PNG file to write.
        title: the figure's title (default: the method, status and iterations).

    Returns:
        The path written.
    """
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    k = np.arange(len(result.errors))
    for ax, values, label in ((axes[0], result.errors, "‖e‖ task error"),
                              (axes[1], result.gradients, "‖J̄ᵀē‖ gradient")):
        ax.semilogy(k, np.maximum(values, 1e-17), "o-", ms=3)
        ax.set_xlabel("iteration")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle(title or f"{result.method}: {result.status} in {result.iterations} iterations")
    return save(fig, path)


def _stacked(t, series, ylabels, path, names=None, title: str = "", bounds=None) -> Path:
    """One panel per series against time: (N, n) arrays get one line per joint, (N,) one line.

    `bounds`: per panel None or (n,) limits drawn dashed at ±limit in the joint's colour.
    """
    plt = pyplot()
    fig, axes = plt.subplots(len(series), 1, figsize=(8, 2 + 1.6 * len(series)), sharex=True)
    for k, (ax, values, ylabel) in enumerate(zip(axes, series, ylabels, strict=True)):
        if values.ndim == 1:
            ax.plot(t, values, "k")
        else:
            for j in range(values.shape[1]):
                line, = ax.plot(t, values[:, j], label=names[j] if names else f"q{j + 1}")
                limit = None if bounds is None or bounds[k] is None else bounds[k][j]
                if limit is not None and limit < float("inf"):
                    for sign in (-1, 1):
                        ax.axhline(sign * limit, color=line.get_color(), ls="--", lw=0.8)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7, ncol=3)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(title)
    return save(fig, path)


def joint_trajectories(t, q, qd, qdd, path, names=None, title: str = "") -> Path:
    """Joint positions, velocities and accelerations against time.

    Args:
        t: (N,) times [s].
        q: (N, n) joint positions [rad].
        qd: (N, n) joint velocities [rad/s].
        qdd: (N, n) joint accelerations [rad/s²].
        path: the PNG file to write.
        names: the n joint names for the legend (default q1, q2, ...).
        title: the figure's title.

    Returns:
        The path written.
    """
    return _stacked(t, (q, qd, qdd), ("q [rad]", "q̇ [rad/s]", "q̈ [rad/s²]"), path, names,
                    title)


def limited_profiles(t, q, qd, qdd, tau, limits, path, names=None, title: str = "") -> Path:
    """q, q̇, q̈ and τ against time with their limits dashed (a `TrajectoryLimits`).

    A panel whose every joint has a finite limit shows each joint's value divided by its
    limit, the limits at ±1: limits of 1.5 and 150 N·m side by side stay readable. A panel with
    unlimited joints shows its values in their units.

    Args:
        t: (N,) times [s].
        q: (N, n) joint positions [rad].
        qd: (N, n) joint velocities [rad/s].
        qdd: (N, n) joint accelerations [rad/s²].
        tau: (N, n) joint torques [N·m].
        limits: the `TrajectoryLimits` (velocity, acceleration, effort; inf: none).
        path: the PNG file to write.
        names: the n joint names for the legend (default q1, q2, ...).
        title: the figure's title.

    Returns:
        The path written.
    """
    series, labels, bounds = [q], ["q [rad]"], [None]
    for values, limit, name, unit in ((qd, limits.velocity, "q̇", "rad/s"),
                                      (qdd, limits.acceleration, "q̈", "rad/s²"),
                                      (tau, limits.effort, "τ", "N·m")):
        limit = np.broadcast_to(np.asarray(limit, dtype=float), (values.shape[1],))
        if np.isfinite(limit).all() and (limit > 0).all():
            series.append(values / limit)
            labels.append(f"{name} / its limit")
            bounds.append(np.ones(values.shape[1]))
        else:
            series.append(values)
            labels.append(f"{name} [{unit}]")
            bounds.append(limit)
    return _stacked(t, tuple(series), tuple(labels), path, names, title, bounds=tuple(bounds))


def line_tracking(line, path, title: str = "") -> Path:
    """The end-effector path against the desired line, and the tracking error over time.

    Args:
        line: a `trajectory.LineTracking` (``t``, ``positions`` and ``desired`` (N, 3) [m]).
        path: the PNG file to write.
        title: the figure's title (default: the level, status and maximum deviation).

    Returns:
        The path written.
    """
    plt = pyplot()
    fig = plt.figure(figsize=(10, 4))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    ax.plot(*line.desired.T, "g--", label="desired line")
    ax.plot(*line.positions.T, "b-", lw=1, label="end effector")
    _label_xyz(ax)
    ax.legend(fontsize=7)
    ax2 = fig.add_subplot(1, 2, 2)
    error = np.linalg.norm(line.positions - line.desired, axis=1)
    ax2.semilogy(line.t, np.maximum(error, 1e-16))
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel("‖p − p_d‖ [m]")
    ax2.grid(True, which="both", alpha=0.3)
    fig.suptitle(title or f"line at {line.level} level: {line.status}, "
                 f"max deviation {line.max_deviation:.2e} m")
    return save(fig, path)


def joint_path(positions, path, title: str = "") -> Path:
    """An end-effector path in 3-D with the straight segment between its ends.

    Args:
        positions: (N, 3) end-effector positions [m].
        path: the PNG file to write.
        title: the figure's title.

    Returns:
        The path written.
    """
    plt = pyplot()
    fig = plt.figure(figsize=(5.5, 4.5))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*positions.T, "b-", label="end effector")
    ax.plot(*np.vstack([positions[0], positions[-1]]).T, "g--", label="straight segment")
    ax.legend(fontsize=7)
    _label_xyz(ax)
    fig.suptitle(title)
    return save(fig, path)


def simulation(log, path, names=None, title: str = "") -> Path:
    """Simulation traces (q, q̇) and the energy against time.

    Args:
        log: a simulation log (``t`` (N,) [s], ``q``, ``qd`` (N, nq), ``energy`` (N,) [J]).
        path: the PNG file to write.
        names: the joint names for the legend (default q1, q2, ...).
        title: the figure's title.

    Returns:
        The path written.
    """
    return _stacked(log.t, (log.q, log.qd, log.energy), ("q [rad]", "q̇ [rad/s]", "energy [J]"),
                    path, names, title)


def servo(log, path, limits=None, names=None, title: str = "") -> Path:
    """A closed loop of differential IK against time.

    Top, the tasks' goal error; bottom, each joint's velocity and its limit (dashed).

    Args:
        log: an `ik.ServoLog`.
        path: the PNG file to write.
        limits: (nq,) velocity limits [rad/s] drawn at ±limit (None or inf: not drawn).
        names: the joint names for the legend (default q1, q2, ...).
        title: the figure's title.

    Returns:
        The path written.
    """
    plt = pyplot()
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    top.semilogy(log.t, np.maximum(log.error, 1e-16))
    top.set_ylabel("task error")
    top.grid(True, which="both", alpha=0.3)
    t = log.t[:-1]
    for j in range(log.qd.shape[1]):
        line, = bottom.plot(t, log.qd[:, j], label=names[j] if names else f"q{j + 1}")
        if limits is not None and np.isfinite(limits[j]):
            for sign in (1, -1):
                bottom.axhline(sign * limits[j], color=line.get_color(), ls="--", lw=0.8)
    bottom.set_ylabel("q̇ [rad/s]")
    bottom.set_xlabel("t [s]")
    bottom.grid(True, alpha=0.3)
    bottom.legend(fontsize=6, ncol=4)
    fig.suptitle(title)
    return save(fig, path)


def receding_horizon(log, tool, targets, path, title: str = "") -> Path:
    """A model-predictive loop: the tool's path against its moving goal, and each re-solve.

    Args:
        log: a `trajectory.RecedingLog` (its solve times and iterations, bottom).
        tool: (S + 1, 3) the tool's positions at the executed states [m] (top, x against y).
        targets: (S, 3) the goal position of each re-solve [m].
        path: the PNG file to write.
        title: the figure's title.

    Returns:
        The path written.
    """
    return receding_horizons({"tool, executed": (log, tool)}, targets, path, title)


def receding_horizons(runs: dict, targets, path, title: str = "") -> Path:
    """Model-predictive loops side by side (full re-solves and real-time iterations, say).

    Args:
        runs: label → (`trajectory.RecedingLog`, (S + 1, 3) the tool's positions at its
            executed states [m]).
        targets: (S, 3) the goal position of each step [m] (the same for every run).
        path: the PNG file to write.
        title: the figure's title.

    Returns:
        The path written: the tool paths against the goal (top), each step's wall time
        (bottom; the iterations on the right axis for a single run).
    """
    plt = pyplot()
    fig, (top, middle) = plt.subplots(2, 1, figsize=(8, 6.5))
    top.plot(targets[:, 0], targets[:, 1], "k--", lw=1, label="goal (moves 1 cm per step)")
    for label, (log, tool) in runs.items():
        top.plot(tool[:, 0], tool[:, 1], lw=1.5, label=label)
        steps = np.arange(len(log.solve_times))
        middle.semilogy(steps, log.solve_times * 1e3, ".", ms=3, label=label)
    top.set_xlabel("x [m]")
    top.set_ylabel("y [m]")
    top.set_aspect("equal", adjustable="datalim")
    top.grid(True, alpha=0.3)
    top.legend(fontsize=7)
    middle.set_xlabel("step (the first builds the solver)")
    middle.set_ylabel("wall time [ms]")
    middle.grid(True, alpha=0.3)
    if len(runs) == 1:
        (log, _), = runs.values()
        twin = middle.twinx()
        twin.step(np.arange(len(log.iterations)), log.iterations, "C1", where="mid", lw=0.8)
        twin.set_ylabel("iterations", color="C1")
        twin.yaxis.get_major_locator().set_params(integer=True)
    else:
        middle.legend(fontsize=7)
    fig.suptitle(title)
    return save(fig, path)


def quintic_vs_ruckig(traj, report, path, title: str = "") -> Path:
    """The quintic against ruckig's trajectory of the same duration, per joint.

    Args:
        traj: the `trajectory.Quintic`.
        report: its `trajectory.RuckigComparison` (ruckig's curves are left out when None).
        path: the PNG file to write.
        title: the figure's title (default: both durations).

    Returns:
        The path written.
    """
    plt = pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    t = report.t
    q, qd, qdd = traj.at_time(t)
    for ax, ours, theirs, label in zip(axes, (q, qd, qdd),
                                       (report.ruckig_q, report.ruckig_qd, report.ruckig_qdd),
                                       ("q", "q̇", "q̈"), strict=True):
        for j in range(q.shape[1]):
            line, = ax.plot(t, ours[:, j], label=f"quintic q{j + 1}")
            if theirs is not None:
                ax.plot(t, theirs[:, j], "--", color=line.get_color(), label=f"ruckig q{j + 1}")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=6, ncol=2)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(title or f"quintic {report.quintic_duration:.2f} s vs ruckig optimum "
                 f"{report.ruckig_duration:.2f} s")
    return save(fig, path)


def study_summary(summary: list[dict], rows: list[dict], out: Path) -> list[Path]:
    """A study's outcomes (stacked bars) and times per solve (box plots) per robot × method.

    The bars stack the solved share and each failure reason (the summary's ``failures_<reason>``
    counts), so that a picture says why a method fails.

    Args:
        summary: the rows of `study.summarize`.
        rows: the result rows of the study (their ``charged_time_s`` for the box plots).
        out: the folder to write into.

    Returns:
        The paths of ``success_rates.png`` and ``times.png`` written into `out`.
    """
    plt = pyplot()
    labels = [f"{s['robot']}\n{s['method']}" for s in summary]
    fig, ax = plt.subplots(figsize=(max(5, 1.05 * len(labels)), 3.5))
    x = np.arange(len(labels))
    bottom = np.array([100 * s["success_rate"] for s in summary])
    ax.bar(x, bottom, label="solved", color="tab:green")
    reasons = [k.removeprefix("failures_") for k in summary[0] if k.startswith("failures_")]
    for reason, color in zip(reasons, ["tab:orange", "tab:red", "tab:purple", "tab:gray"],
                             strict=False):
        share = np.array([100 * s[f"failures_{reason}"] / s["samples"] for s in summary])
        ax.bar(x, share, bottom=bottom, label=f"failed: {reason}", color=color)
        bottom = bottom + share
    ax.set_xticks(x, labels, fontsize=7)
    ax.set_ylabel("samples [%]")
    ax.set_ylim(0, 100)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    paths = [save(fig, Path(out) / "success_rates.png")]
    fig, ax = plt.subplots(figsize=(max(5, 1.05 * len(labels)), 3.5))
    data = [[1e3 * r["charged_time_s"] for r in rows
             if (r["robot"], r["method"]) == (s["robot"], s["method"])] for s in summary]
    ax.boxplot(data, showfliers=False)
    ax.set_xticks(range(1, len(labels) + 1), labels, fontsize=7)
    ax.set_yscale("log")
    ax.set_ylabel("time per solve [ms]")
    paths.append(save(fig, Path(out) / "times.png"))
    return paths
