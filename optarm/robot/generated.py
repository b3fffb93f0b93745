"""Generated robots: a serial chain of any length, for scaling studies and tests.

``chain<N>`` (e.g. ``chain60``) is a name `load_robot` resolves: N revolute joints whose axes
cycle through z, y, x, with links 0.1 m long, masses and inertias of solid cylinders, and
limits of ±π (velocity 3 rad/s, effort 100 N m). The URDF is written once per N into the
compile cache's ``robots`` folder (it is what Pinocchio's parser reads).
"""

from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path

from optarm.errors import InputError

__all__ = ["CHAIN", "chain_urdf", "chain_size", "MAX_CHAIN"]

CHAIN = re.compile(r"chain(\d+)")
"""Names of generated chains: ``chain<N>``."""
MAX_CHAIN = 500
"""The longest chain `chain_urdf` writes."""

_AXES = ("0 0 1", "0 1 0", "1 0 0")
_LENGTH = 0.1
_RADIUS = 0.02
_MASS = 0.5


def chain_size(name: str) -> int | None:
    """N of a ``chain<N>`` name, else None."""
    match = CHAIN.fullmatch(name)
    return int(match.group(1)) if match else None


def _link(name: str) -> str:
    ixx = _MASS * (3 * _RADIUS**2 + _LENGTH**2) / 12
    izz = _MASS * _RADIUS**2 / 2
    return (f'  <link name="{name}">\n'
            f'    <inertial><origin xyz="0 0 {_LENGTH / 2}"/><mass value="{_MASS}"/>'
            f'<inertia ixx="{ixx:.6g}" iyy="{ixx:.6g}" izz="{izz:.6g}" ixy="0" ixz="0" iyz="0"/>'
            '</inertial>\n'
            f'    <visual><origin xyz="0 0 {_LENGTH / 2}"/><geometry>'
            f'<cylinder radius="{_RADIUS}" length="{_LENGTH}"/></geometry></visual>\n'
            f'    <collision><origin xyz="0 0 {_LENGTH / 2}"/><geometry>'
            f'<cylinder radius="{_RADIUS}" length="{_LENGTH}"/></geometry></collision>\n'
            '  </link>\n')


def chain_text(n: int) -> str:
    """The URDF of an n-joint chain (see the module docstring).

    Raises:
        InputError: n is not an integer in [1, `MAX_CHAIN`].
    """
    if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= MAX_CHAIN:
        raise InputError(f"A generated chain has 1 to {MAX_CHAIN} joints. Got {n!r}.")
    parts = [f'<?xml version="1.0"?>\n<robot name="chain{n}">\n', '  <link name="base"/>\n']
    parent = "base"
    for i in range(1, n + 1):
        child = f"link{i}"
        parts.append(_link(child))
        z = 0.05 if i == 1 else _LENGTH
        parts.append(
            f'  <joint name="joint{i}" type="revolute"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="0 0 {z}"/><axis xyz="{_AXES[(i - 1) % 3]}"/>'
            '<limit lower="-3.14159" upper="3.14159" velocity="3" effort="100"/></joint>\n')
        parent = child
    parts.append('  <link name="ee_link"/>\n'
                 f'  <joint name="ee_fixed" type="fixed"><parent link="{parent}"/>'
                 f'<child link="ee_link"/><origin xyz="0 0 {_LENGTH}"/></joint>\n</robot>\n')
    return "".join(parts)


def chain_urdf(n: int, directory: Path) -> Path:
    """Write the n-joint chain's URDF into `directory` (once) and return its path."""
    text = chain_text(n)
    directory.mkdir(mode=0o700, parents=True, exist_ok=True)
    path = directory / f"chain{n}.urdf"
    if not path.exists() or path.read_text() != text:
        fd, tmp = tempfile.mkstemp(dir=directory, suffix=".urdf")
        with os.fdopen(fd, "w") as out:
            out.write(text)
        os.replace(tmp, path)   # concurrent writers never leave half a file
    return path
