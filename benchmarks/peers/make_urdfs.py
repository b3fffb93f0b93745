#!/usr/bin/env python3
"""Write the mesh-free URDF copies the peer scripts load (stdlib only; run with any python3).

For each robot it writes, under benchmarks/peers/urdf/ (not tracked: made by the benchmark):
  <robot>.urdf         no <visual>/<collision>; Panda: finger joints made fixed (at 0, their
                       neutral value, as optarm locks them) and <safety_controller> dropped,
                       so every peer solves over the 7 arm joints only.
  <robot>_mujoco.urdf  the same plus a <mujoco><compiler fusestatic="false"/></mujoco> block:
                       MuJoCo's URDF import otherwise fuses links hanging on fixed joints into
                       their parent, and the end-effector bodies (ee_link, panda_hand) vanish.

The sources: optarm's shipped ur5.urdf and example-robot-data's panda.urdf of the Python
that runs this (optarm's environment).
"""
from __future__ import annotations

import glob
import xml.etree.ElementTree as ET
from pathlib import Path

OUT = Path(__file__).resolve().parent / "urdf"
UR5_SRC = Path(__file__).resolve().parents[2] / "optarm" / "urdf" / "ur5.urdf"


def _panda() -> list[str]:
    import importlib.metadata

    share = importlib.metadata.distribution("example-robot-data").locate_file("cmeel.prefix/share")
    return glob.glob(str(Path(share) / "example-robot-data/robots/panda_description/urdf/"
                         "panda.urdf"))
FIXED_JOINTS = {"panda": ("panda_finger_joint1", "panda_finger_joint2")}


def strip(src: Path, robot: str) -> ET.ElementTree:
    tree = ET.parse(src)
    root = tree.getroot()
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                link.remove(element)
    for joint in root.findall("joint"):
        for element in joint.findall("safety_controller"):
            joint.remove(element)
        if joint.get("name") in FIXED_JOINTS.get(robot, ()):
            joint.set("type", "fixed")
            for tag in ("axis", "limit", "mimic", "dynamics"):
                for element in joint.findall(tag):
                    joint.remove(element)
    return tree


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    panda = sorted(_panda())
    if not panda:
        raise SystemExit("example-robot-data's panda.urdf not found")
    for robot, src in (("ur5", UR5_SRC), ("panda", Path(panda[0]))):
        tree = strip(src, robot)
        ET.indent(tree)
        tree.write(OUT / f"{robot}.urdf", xml_declaration=True, encoding="utf-8")
        mujoco = ET.SubElement(tree.getroot(), "mujoco")
        ET.SubElement(mujoco, "compiler", fusestatic="false", discardvisual="true",
                      balanceinertia="true")
        ET.indent(tree)
        tree.write(OUT / f"{robot}_mujoco.urdf", xml_declaration=True, encoding="utf-8")
        print(f"{robot}: {src} -> {OUT / f'{robot}.urdf'}, {OUT / f'{robot}_mujoco.urdf'}")


if __name__ == "__main__":
    main()
