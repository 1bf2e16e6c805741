"""GaitIndicator: shows in Meshcat (live and in the recording) which finger is gaiting.

A sphere in the finger's colour lights up over its knuckle while that finger relocates; the
contact forces are drawn by Drake's ContactVisualizer beside it.
"""

from pydrake.geometry import Meshcat, Rgba, Sphere
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from drake_gait.hand import N_FINGERS, HandModel

FINGER_RGBA = [Rgba(0.9, 0.2, 0.2, 1.0), Rgba(0.2, 0.8, 0.2, 1.0), Rgba(0.2, 0.35, 0.95, 1.0),
               Rgba(0.95, 0.75, 0.1, 1.0)]
"""The colours of fingers 0–3 in hand.sdf and in the figures."""
MARKER_LIFT = 0.03
"""How far above its knuckle a finger's marker floats (m)."""


def marker_path(k: int) -> str:
    return f"/gait/finger{k}"


class GaitIndicator(LeafSystem):
    """Publishes the breaking finger to Meshcat at ``period``.

    .. pydrake_system::

        name: GaitIndicator
        input_ports:
        - breaking_finger
    """

    def __init__(self, meshcat: Meshcat, period: float = 1 / 30):
        super().__init__()
        self._meshcat = meshcat
        self._input = self.DeclareVectorInputPort("breaking_finger", 1)
        hand = HandModel()
        hand.update(hand.q_mid)
        for k in range(N_FINGERS):
            knuckle = hand.plant.GetFrameByName(f"finger{k}_knuckle").CalcPoseInWorld(
                hand.context)
            meshcat.SetObject(marker_path(k), Sphere(0.008), FINGER_RGBA[k])
            meshcat.SetTransform(marker_path(k), RigidTransform(
                knuckle.translation() + [0.0, 0.0, MARKER_LIFT]))
            meshcat.SetProperty(marker_path(k), "visible", False)
        # Only what the viewer shows changes here, so a Python attribute is the right memory:
        # the properties are sent when the gaiting finger changes, not every frame.
        self._shown = None
        self.DeclarePeriodicPublishEvent(period, 0.0, self._publish)
        self.DeclareInitializationPublishEvent(self._publish)
        self.DeclareForcedPublishEvent(self._publish)

    def _publish(self, context):
        (value,) = self._input.Eval(context)
        gaiting = int(round(value)) if value == value else -1  # NaN: nobody
        if gaiting == self._shown:
            return
        t = context.get_time()
        for k in range(N_FINGERS):
            self._meshcat.SetProperty(marker_path(k), "visible", k == gaiting,
                                      time_in_recording=t)
        self._shown = gaiting
