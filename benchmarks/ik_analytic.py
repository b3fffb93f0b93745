"""Every IK branch in closed form: optarm's `ik.all_solutions` against eaik, side by side.

For seeded random configurations q_k (within the limits and ±π; a 7-joint arm's held joint at
0.3 rad) of the UR5 and the UR10 (example-robot-data), a Puma 560, a KUKA iiwa 14 (joint 1
held), the Panda (joint 7 held), an xArm 6 (robotics-toolbox-python's rtbdata descriptions),
the SO-100 (example-robot-data) and four arms made here (spherical wrists whose position
axes meet 2-3, are parallel 1-2, or are general; axes 1-3 parallel), each solver gets the
pose of q_k by its own forward kinematics (optarm's ee frame; eaik's end frame) and returns
every branch; the
joint-angle sets are compared modulo 2π (eaik's branches: those on the pose by its own
forward kinematics within 1e-9, duplicates merged; its `is_LS` flag is not used, as it marks
every branch of some classes, the exact ones too). Reported: poses whose sets agree, branches
per pose, the true q among them, the worst FK residual of optarm's branches, and the time per
pose (eaik's C++ from Python, one pose a call and batched on one thread; optarm's generated C
from Python, one pose a call (`ik.all_solutions`) and batched (`ik.all_solutions_batch`), and
timed in C, and its NumPy reference on the first `--reference-poses`; best of 5 loops over the
poses).

eaik runs in its own environment (``--eaik-python``, default ``/work/venvs/eaik/bin/python``;
``pip install eaik numpy`` there); without it only optarm's rows are printed. eaik reads the
URDF itself where its reader loads it (UR5, UR10, Puma, iiwa: an independent model); the Panda
(its xacro-made URDF) and the xArm 6 (a xacro) are given to eaik's ``HPRobot`` as the joint
axes and offsets of optarm's model at q = 0 — its forward kinematics of them is checked
against optarm's (the positions agree to the printed digits).

Run: ``python benchmarks/ik_analytic.py`` (results in ``benchmarks/results/ik_analytic.md``;
``--robots ur5 panda --poses 200`` for a short run).
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import subprocess
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np
from _common import machine, markdown_table

import optarm
from optarm import codegen, ik
from optarm.compile import FLAGS, compiler
from optarm.ik.analytic.chains import chain
from optarm.ik.analytic.export import compiled_solver
from optarm.ik.analytic.solutions import reference_solutions

_EAIK = textwrap.dedent("""
    import json, sys, time
    import numpy as np
    spec = json.loads(sys.argv[1])
    qs = np.array(json.loads(sys.stdin.read()))
    fixed = [tuple(f) for f in spec["fixed"]]
    if "urdf" in spec:
        from eaik.IK_URDF import UrdfRobot
        robot = UrdfRobot(spec["urdf"], fixed)
    else:
        from eaik.IK_HP import HPRobot
        robot = HPRobot(np.array(spec["H"]), np.array(spec["P"]), fixed)
    if not robot.hasKnownDecomposition():
        print(json.dumps({"family": str(robot.getKinematicFamily())}))
        sys.exit(0)
    poses = [robot.fwdKin(q) for q in qs]
    out = []
    for T in poses:
        s = robot.IK(T)
        kept = []   # (on the pose by its own FK, duplicates merged: its is_LS flags mark
        for q in s.Q:   # every branch of some classes, the exact ones too)
            if np.abs(robot.fwdKin(q) - T).max() <= 1e-9 and all(
                    np.abs((q - o + np.pi) % (2 * np.pi) - np.pi).max() > 1e-9 for o in kept):
                kept.append(q)
        out.append([list(map(float, q)) for q in kept])
    best = batched = float("inf")
    for _ in range(5):
        start = time.perf_counter()
        for T in poses:
            robot.IK(T)
        best = min(best, (time.perf_counter() - start) / len(poses))
        start = time.perf_counter()
        robot.IK_batched(poses, 1)
        batched = min(batched, (time.perf_counter() - start) / len(poses))
    print(json.dumps({"solutions": out, "per_pose_us": best * 1e6,
                      "batched_us": batched * 1e6,
                      "family": str(robot.getKinematicFamily()),
                      "positions": [list(map(float, T[:3, 3])) for T in poses[:20]]}))
""")

HELD = 0.3
"""The value [rad] of a 7-joint arm's held joint."""


def _rtb(relative: str) -> Path:
    import importlib.util
    spec = importlib.util.find_spec("rtbdata")
    if spec is None or not spec.submodule_search_locations:
        raise FileNotFoundError("rtbdata (pip install roboticstoolbox-python) is not installed")
    return Path(list(spec.submodule_search_locations)[0]) / relative


def _erd(file: str) -> optarm.Robot:
    """A description of example-robot-data by its file name."""
    from optarm.robot.registry import example_robot_data_share
    share = example_robot_data_share()
    path = next((share / "example-robot-data" / "robots").rglob(file))
    return optarm.Robot.from_urdf(path, package_dirs=[share])


def _arm(name: str, joints: list[tuple[tuple, tuple]]) -> optarm.Robot:
    """A 6R arm of revolute joints (origin from the joint before [m], axis), limits ±3.1 rad,
    a tool 0.1 m out along z (rolled 0.3 rad)."""
    inertial = ('<inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" '
                'iyz="0" izz="0.01"/></inertial>')
    links = "".join(f'<link name="l{k}">{inertial}</link>' for k in range(7))
    body = "".join(
        f'<joint name="j{k + 1}" type="revolute"><parent link="l{k}"/><child link="l{k + 1}"/>'
        f'<origin xyz="{" ".join(map(str, xyz))}"/><axis xyz="{" ".join(map(str, axis))}"/>'
        '<limit lower="-3.1" upper="3.1" effort="10" velocity="2"/></joint>'
        for k, (xyz, axis) in enumerate(joints))
    tool = ('<link name="tool"/><joint name="tool_joint" type="fixed"><parent link="l6"/>'
            '<child link="tool"/><origin xyz="0 0 0.1" rpy="0.3 0 0"/></joint>')
    return optarm.Robot.from_urdf(f'<robot name="{name}">{links}{body}{tool}</robot>',
                                  ee_frame="tool", name=name)


WRIST = [((0.3, 0.0, 0.05), (0, 0, 1)), ((0.0, 0.0, 0.0), (0, 1, 0)),
         ((0.0, 0.0, 0.0), (0, 0, 1))]
"""A ZYZ spherical wrist (joints 4-6)."""

ROBOTS = {
    "ur5": (lambda: optarm.load_robot("ur5"), None, "urdf"),
    "ur10": (lambda: optarm.load_robot("ur10"), None, "urdf"),
    "puma560": (lambda: optarm.Robot.from_urdf(_rtb(
        "xacro/unimation_puma560_description/urdf/puma560_robot.urdf")), None, "urdf"),
    "iiwa14": (lambda: optarm.Robot.from_urdf(_rtb(
        "xacro/kuka_description/kuka_lbr_iiwa/urdf/lbr_iiwa_14_r820.urdf")), "joint_a1", "urdf"),
    "panda": (lambda: optarm.load_robot("panda"), "panda_joint7", "hp"),
    "xarm6": (lambda: optarm.Robot.from_urdf(_rtb(
        "armer_xarm/data/xacro/robots/xarm6/xarm6.xacro")), None, "hp"),
    "so100": (lambda: _erd("so100.urdf"), None, "hp"),
    # (made here: spherical wrists with axes 2 and 3 meeting, with axes 1 and 2 parallel, and
    # with axes 1 to 3 general; three parallel axes 1, 2, 3 with axes 5 and 6 meeting)
    "wrist23m": (lambda: _arm("wrist_2_3_meet", [((0, 0, 0), (0, 0, 1)),
                                                ((0.1, 0, 0.4), (0, 1, 0)),
                                                ((0, 0.15, 0), (1, 0, 0)), *WRIST]),
                 None, "hp"),
    "wrist12p": (lambda: _arm("wrist_1_2_parallel", [((0, 0, 0), (0, 0, 1)),
                                                    ((0.3, 0, 0.2), (0, 0, 1)),
                                                    ((0.25, 0, 0), (0, 1, 0)), *WRIST]),
                 None, "hp"),
    "wrist5": (lambda: _arm("wrist_general", [((0, 0, 0), (0, 0, 1)), ((0.1, 0, 0.4), (0, 1, 0)),
                                             ((0, 0.15, 0.3), (1, 0, 0)), *WRIST]), None, "hp"),
    "parallel123": (lambda: _arm("parallel_1_2_3", [((0, 0, 0), (0, 1, 0)),
                                                   ((0.3, 0, 0.1), (0, 1, 0)),
                                                   ((0.25, 0, 0.05), (0, 1, 0)),
                                                   ((0.1, 0, 0), (0, 0, 1)),
                                                   ((0, 0.08, 0.1), (1, 0, 0)),
                                                   ((0, 0, 0), (0, 0, 1))]), None, "hp"),
}
"""name: (loader, the joint held at `HELD` or None, how eaik reads it)."""


def _eaik_spec(robot, held: str | None, how: str) -> dict:
    fixed = [[robot.joint_names.index(held), HELD]] if held else []
    if how == "urdf":
        return {"urdf": str(robot.urdf_path), "fixed": fixed}
    c = chain(robot)
    offsets = [c.points[0], *np.diff(c.points, axis=0), c.home[:3, 3] - c.points[-1]]
    return {"H": c.axes.tolist(), "P": np.array(offsets).tolist(), "fixed": fixed}


def _set_gap(a: np.ndarray, b: np.ndarray) -> float:
    """The largest distance [rad, modulo 2π, max over joints] from a branch of one set to the
    nearest of the other (inf when the counts differ)."""
    if len(a) != len(b):
        return math.inf
    if not len(a):
        return 0.0
    d = np.abs((a[:, None, :] - b[None, :, :] + math.pi) % (2 * math.pi) - math.pi).max(axis=2)
    return float(max(d.min(axis=1).max(), d.min(axis=0).max()))


def _agreement(ours, theirs) -> str:
    """Poses whose sets agree within 1e-9 rad, and how far the others are."""
    gaps = [_set_gap(a, b) for a, b in zip(ours, theirs, strict=True)]
    same = sum(g <= 1e-9 for g in gaps)
    text = f"{same}/{len(gaps)}"
    others = [g for g in gaps if g > 1e-9]
    if others:
        counts = sum(math.isinf(g) for g in others)
        finite = [g for g in others if math.isfinite(g)]
        text += (f" (the {len(others)} others: " + (f"within {max(finite):.1e} rad" if finite
                                                    else "") +
                 (f"{', ' if finite else ''}{counts} with other counts" if counts else "") + ")")
    return text


_TIMER = textwrap.dedent("""
    #define _POSIX_C_SOURCE 199309L
    #include <stdio.h>
    #include <stdlib.h>
    #include <time.h>
    #include "bench.h"
    int main(int argc, char **argv) {
      int n = atoi(argv[2]), k, r, count, total = 0;
      const double held[1] = {HELD};
      double *T = malloc(sizeof(double) * 16 * n), q[8 * 64 * 64 * NQ], best = 1e300;
      FILE *f = fopen(argv[1], "rb");
      if (!f || fread(T, sizeof(double), 16 * (size_t)n, f) != 16 * (size_t)n) return 1;
      fclose(f);
      for (r = 0; r < 5; ++r) {
        struct timespec a, b;
        double t;
        total = 0;
        clock_gettime(CLOCK_MONOTONIC, &a);
        for (k = 0; k < n; ++k) {
          bench_ik_all(T + 16 * k, held, 8, 8 * 64 * 64, q, NULL, &count);
          total += count;
        }
        clock_gettime(CLOCK_MONOTONIC, &b);
        t = (b.tv_sec - a.tv_sec) + 1e-9 * (b.tv_nsec - a.tv_nsec);
        if (t < best) best = t;
      }
      printf("%.6f %d\\n", best / n * 1e6, total);
      free(T);
      return 0;
    }
""")


def _c_timer(robot, poses: np.ndarray, folder: Path):
    """A call that times the generated <prefix>_ik_all in C: µs per pose (-O3, best of 5
    loops; a held joint at `HELD`), built once in `folder`."""
    code = codegen.generate(robot, ("ik_all",), folder, prefix="bench")
    (folder / "main.c").write_text(_TIMER.replace("NQ", str(robot.nq)).replace(
        "HELD", repr(HELD)))
    np.ascontiguousarray(np.transpose(poses, (0, 2, 1))).tofile(folder / "poses.bin")
    subprocess.run([compiler(), "-std=c99", *FLAGS[:1], str(folder / "main.c"),
                    str(code.source), "-I", str(folder), "-lm", "-o",
                    str(folder / "timer")], check=True)

    def run() -> float:
        out = subprocess.run([str(folder / "timer"), str(folder / "poses.bin"),
                              str(len(poses))], capture_output=True, text=True, check=True)
        return float(out.stdout.split()[0])
    return run


def _python_times(robot, poses: np.ndarray, free) -> tuple[float, float]:
    """[s] per pose of `ik.all_solutions` one pose a call and of `all_solutions_batch`,
    best of 5 loops."""
    best = batched = math.inf
    for _ in range(5):
        start = time.perf_counter()
        for T in poses:
            ik.all_solutions(robot, T, free=free)
        best = min(best, (time.perf_counter() - start) / len(poses))
        start = time.perf_counter()
        ik.all_solutions_batch(robot, poses, free=free)
        batched = min(batched, (time.perf_counter() - start) / len(poses))
    return best, batched


def _eaik(eaik_python: str, spec: dict, qs: np.ndarray) -> dict:
    """eaik's answers and times (its own environment); {"error": why} when it did not run."""
    try:
        proc = subprocess.run([eaik_python, "-c", _EAIK, json.dumps(spec)],
                              input=json.dumps(qs.tolist()), capture_output=True, text=True,
                              check=True, timeout=1200)
    except (OSError, subprocess.SubprocessError) as error:
        reason = getattr(error, "stderr", None) or str(error)
        return {"error": reason.strip().splitlines()[-1][:80]}
    return json.loads(proc.stdout)


def _true_found(qs, sets) -> int:
    return sum(any(np.abs((q - x + math.pi) % (2 * math.pi) - math.pi).max() < 1e-6
                   for x in found) for q, found in zip(qs, sets, strict=True))


def _rows(robot, qs, reference_poses, eaik_python, held, how, rounds):
    """The table's rows of one robot. Timings in `rounds` interleaved rounds (optarm from
    Python, its C, eaik), each figure the fastest of its rounds: the machine's speed swings."""
    free = {held: HELD} if held else None
    poses = robot.batch("fk", qs)
    d = ik.decomposition(robot, free=free)
    spec = _eaik_spec(robot, held, how)
    rows, ours, timer = [], None, None
    folder = Path(tempfile.mkdtemp())
    if d.kind is not None:
        assert compiled_solver(robot, robot.ee_frame, (held,) if held else ()) is not None, \
            "no C compiler"
        ours = [ik.all_solutions(robot, T, free=free) for T in poses]
        timer = _c_timer(robot, poses, folder)
    best = {"py": math.inf, "batch": math.inf, "c": math.inf, "e": math.inf, "eb": math.inf}
    eaik = None
    for _ in range(rounds):
        if ours is not None:
            py, batch = _python_times(robot, poses, free)
            best.update(py=min(best["py"], py), batch=min(best["batch"], batch),
                        c=min(best["c"], timer()))
        run = _eaik(eaik_python, spec, qs)
        eaik = eaik or run
        if "solutions" in run:
            best.update(e=min(best["e"], run["per_pose_us"]),
                        eb=min(best["eb"], run["batched_us"]))
        else:
            break
    shutil.rmtree(folder, ignore_errors=True)
    if ours is None:
        rows.append([robot.name, "optarm", "–", "–", "–", "–", f"{d}"])
    else:
        rows += _our_rows(robot, qs, poses, ours, best, reference_poses, d, free)
    return rows + _eaik_rows(robot, qs, poses, ours, eaik, best, how), d


def _our_rows(robot, qs, poses, ours, best, reference_poses, d, free) -> list:
    worst_fk = max(float(np.abs(robot.batch("fk", s.q) - T).max())
                   for s, T in zip(ours, poses, strict=True) if len(s))
    c = chain(robot, None, free)
    m = min(reference_poses, len(poses))
    start = time.perf_counter()
    ref = [reference_solutions(robot, T, c, d, 8, 0.0) for T in poses[:m]]
    per = (time.perf_counter() - start) / m
    same = sum(_set_gap(a.q, b.q) <= 1e-9 for a, b in zip(ours[:m], ref, strict=True))
    return [[robot.name, "optarm, generated C from Python (all_solutions)",
             f"{best['py'] * 1e6:.1f}", f"{np.mean([len(s) for s in ours]):.2f}",
             f"{_true_found(qs, [s.q for s in ours])}/{len(qs)}", f"{worst_fk:.1e}", "–"],
            [robot.name, "optarm, generated C from Python (all_solutions_batch)",
             f"{best['batch'] * 1e6:.1f}", "", "", "", ""],
            [robot.name, "optarm, generated C timed in C", f"{best['c']:.2f}", "", "", "", ""],
            [robot.name, f"optarm, NumPy reference (first {m})", f"{per * 1e6:.0f}",
             f"{np.mean([len(s) for s in ref]):.2f}", "", "", f"{same}/{m}"]]


def _eaik_rows(robot, qs, poses, ours, eaik, best, how) -> list:
    reader = "its URDF reader" if how == "urdf" else "HPRobot of optarm's axes"
    if "error" in eaik:
        return [[robot.name, "eaik 1.2", "–", "–", "–", "–", f"not run: {eaik['error']}"]]
    if "solutions" not in eaik:
        return [[robot.name, f"eaik 1.2 ({reader})", "–", "–", "–", "–",
                 f"no decomposition: {eaik['family']}"]]
    gap = float(np.abs(np.array(eaik["positions"]) - poses[:20, :3, 3]).max())
    theirs = [np.array(t).reshape(-1, robot.nq) for t in eaik["solutions"]]
    agree = "– (optarm: no class)" if ours is None else _agreement([s.q for s in ours], theirs)
    return [[robot.name, f"eaik 1.2 ({eaik['family']}; {reader}), from Python (IK)",
             f"{best['e']:.1f}", f"{np.mean([len(t) for t in theirs]):.2f}",
             f"{_true_found(qs, theirs)}/{len(qs)}",
             f"positions vs optarm's {gap:.0e}" if how == "hp" else "–", agree],
            [robot.name, "eaik 1.2, from Python (IK_batched, 1 thread)", f"{best['eb']:.1f}",
             "", "", "", ""]]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", nargs="+", default=list(ROBOTS), choices=list(ROBOTS))
    parser.add_argument("--poses", type=int, default=10000)
    parser.add_argument("--reference-poses", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eaik-python", default="/work/venvs/eaik/bin/python")
    parser.add_argument("--rounds", type=int, default=3,
                        help="interleaved timing rounds (each figure the fastest)")
    args = parser.parse_args()
    rows, classes = [], []
    for name in args.robots:
        load, held, how = ROBOTS[name]
        robot = load()
        rng = np.random.default_rng(args.seed)
        qs = rng.uniform(np.maximum(robot.lower, -math.pi), np.minimum(robot.upper, math.pi),
                         (args.poses, robot.nq))
        if held:
            qs[:, robot.joint_names.index(held)] = HELD
        found, d = _rows(robot, qs, args.reference_poses, args.eaik_python, held, how,
                         args.rounds)
        rows += found
        classes.append(f"{name}" + (f" ({held} held at {HELD})" if held else "") + f": {d}")
        for row in found:
            print(" | ".join(row), flush=True)
    text = "\n".join([
        "# Every IK branch in closed form: optarm against eaik", "", machine(), "",
        f"Command: `python benchmarks/ik_analytic.py --robots {' '.join(args.robots)} --poses "
        f"{args.poses} --seed {args.seed} --rounds {args.rounds}` (random configurations within "
        "the limits and ±π; the same sets: every branch of one found by the other within 1e-9 "
        "rad, modulo 2π; each time the fastest of the interleaved rounds)",
        "", "The class optarm finds (eaik's family is in the table):",
        "", *(f"- {c}" for c in classes), "",
        markdown_table(["robot", "solver", "µs per pose", "branches per pose", "true q found",
                        "worst FK error", "same set as optarm's C"], rows), ""])
    out = Path(__file__).parent / "results" / "ik_analytic.md"
    out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
