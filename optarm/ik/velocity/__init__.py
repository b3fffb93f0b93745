"""Differential IK at control rate: `VelocityController`, `Limits`, `velocity`, `servo`.

`limits` holds the tick's limits, `kernel` its QP objective (CasADi), `native` the C tick,
`controller` the per-tick API, `servo` closed loops.
"""

from optarm.ik.velocity import export as _export  # noqa: F401  (registers the C export)
from optarm.ik.velocity.controller import TICK_STATUSES, TickInfo, VelocityController, velocity
from optarm.ik.velocity.limits import Limits
from optarm.ik.velocity.servo import ServoLog, servo

__all__ = ["VelocityController", "Limits", "TickInfo", "velocity", "TICK_STATUSES", "servo",
           "ServoLog"]
