"""The lab's section 2.5: a quintic joint move against ruckig, a Cartesian line, and pictures.

Writes a plot of the line tracking and an offline meshcat page of the UR5 following the line
into a temporary folder (or the folder given as the first argument).

Run: ``python examples/05_trajectories_and_pictures.py [OUT_DIR]``
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

import optarm
from optarm import ik, plots, trajectory, viz


def main(out: str | None = None) -> None:
    """Quintic vs ruckig on the ur4, then the UR5 along a line at velocity level."""
    ur4 = optarm.load_robot("ur4")
    q0 = np.array([np.pi, -np.pi / 8, -np.pi / 6, 0.0])
    q_f = ik.solve(ur4, ik.PositionRoll([-0.5, -0.2, 0.5, np.pi / 3]), q0, line_search=True).q
    quintic = trajectory.Quintic(q0, q_f, 3.0)
    report = trajectory.compare_with_ruckig(quintic, ur4.velocity_limit, 5.0, 50.0)
    print(f"quintic {report.quintic_duration:.2f} s within the limits: {report.within_limits}; "
          f"ruckig's optimum {report.ruckig_duration:.3f} s")

    ur5 = optarm.load_robot("ur5")
    q_init = np.array([np.pi, -np.pi / 8, -np.pi / 6, 0.0, np.pi / 2, 0.0])
    start = ur5.fk(q_init)[:3, 3]
    line = trajectory.track_line(ur5, start, [0.5, -0.2, 0.5], 3.0, level="velocity",
                                 q_init=q_init)
    print(f"line at velocity level: {line.status}, {line.max_deviation:.2e} m off the segment")

    folder = Path(out or tempfile.mkdtemp(prefix="optarm_example_"))
    png = plots.line_tracking(line, folder / "line.png")
    scene = viz.Scene()
    scene.add_line(start, [0.5, -0.2, 0.5], name="desired")
    scene.add_path(line.positions[::20])
    scene.animate(scene.add_robot(ur5, line.q[0]), line.t[::20], line.q[::20])
    page = scene.save_html(folder / "line.html")
    print(f"wrote {png} and {page}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else None)
