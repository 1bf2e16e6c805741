"""ObjectDisturbance: the scenario's external pushes on the object (sim side)."""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import LeafSystem

from drake_gait.scenario import DisturbanceWindow


def disturbance_force(t: float, windows: list[DisturbanceWindow]) -> np.ndarray:
    """The total world-frame force (N) of every window active at t (start <= t < end)."""
    total = np.zeros(3)
    for w in windows:
        if w.start <= t < w.end:
            total += w.force
    return total


class ObjectDisturbance(LeafSystem):
    """Applies ``disturbance_force`` at the object's origin through the plant's
    applied-spatial-force input.

    .. pydrake_system::

        name: ObjectDisturbance
        output_ports:
        - applied_spatial_force
    """

    def __init__(self, body_index: BodyIndex, windows: list[DisturbanceWindow]):
        super().__init__()
        self._body_index = body_index
        self._windows = list(windows)
        # The plant reads this every step; the force only takes a few values (one per overlap
        # of windows), so each is built once: constructing the force costs ~15 µs a step.
        self._pushes = {}
        self.DeclareAbstractOutputPort(
            "applied_spatial_force",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc,
            prerequisites_of_calc={self.time_ticket()},
        )

    def _calc(self, context, output):
        f = disturbance_force(context.get_time(), self._windows)
        key = f.tobytes()
        pushes = self._pushes.get(key)
        if pushes is None:
            push = ExternallyAppliedSpatialForce()
            push.body_index = self._body_index
            push.p_BoBq_B = np.zeros(3)
            push.F_Bq_W = SpatialForce(tau=np.zeros(3), f=f)
            pushes = self._pushes[key] = [push]
        output.set_value(pushes)
