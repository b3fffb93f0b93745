"""The centre of mass as a task: over a support point, within a region."""

from __future__ import annotations

from numpy.typing import ArrayLike

from optarm.ik.tasks.base import Task, built_in, vector_target

__all__ = ["Com"]


@built_in()
class Com(Task):
    """Place the centre of mass: e = c(q) − c_d (3 rows, world axes) [m].

    c is the mass-weighted mean of the moving bodies' centres of mass (Pinocchio's
    ``centerOfMass``); its Jacobian is exact. ``tolerance=[0.05, 0.05, inf]`` keeps it within a
    5 cm square over a support point, at any height.

    Args:
        p: (3,) target position of the centre of mass [m].
        weight, tolerance, name: as `Task` (one or 3 numbers; default name "com").
    """

    def __init__(self, p: ArrayLike, *, weight: ArrayLike = 1.0, tolerance: ArrayLike = 0.0,
                 name: str | None = None):
        super().__init__(p, weight=weight, tolerance=tolerance, name=name, size=3)

    def check_target(self, value):
        return vector_target(self, value, 3, "a position [m]", "p")

    def frames(self):
        return ()

    def error(self, model, target):
        return model.com() - target

    def default_name(self, robot) -> str:
        return self.name or "com"
