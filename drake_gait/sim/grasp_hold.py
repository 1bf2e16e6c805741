"""GraspHoldReference: the interim joint-space grasp-and-hold controller.

It stands in for the paper's controller until the gait planner and the manipulation controller
are wired: the hand's actuators run Drake's implicit (SAP) joint PD, and this system feeds them
a posture that squeezes the object, lifted along the task's quintic profile. It neither rotates
the object nor reads anything at run time; its two postures come from the sim side's initial
grasp, so it is a baseline, not the paper's controller.
"""

import numpy as np
from pydrake.systems.framework import LeafSystem

from drake_gait.systems.desired_motion import lift_profile

HOLD_SQUEEZE = 0.006
"""How deep inside the surface the hold posture's fingertip targets lie (m)."""
HOLD_STIFFNESS = 5.0
"""Joint stiffness of the hold (N·m/rad); damping is 1/20 of it. The baseline's own tuning,
not the scenario's: no scenario runs it, only the benchmark (``diagram.build_hold_diagram``)."""


class GraspHoldReference(LeafSystem):
    """Desired hand state [q_d, v_d] blending the resting and the lifted squeeze postures.

    .. pydrake_system::

        name: GraspHoldReference
        output_ports:
        - desired_state
    """

    def __init__(self, q_rest: np.ndarray, q_lifted: np.ndarray, lift_duration: float):
        super().__init__()
        self._q_rest = np.asarray(q_rest, float)
        self._dq = np.asarray(q_lifted, float) - self._q_rest
        self._duration = lift_duration
        self.DeclareVectorOutputPort("desired_state", 2 * len(q_rest), self._calc)

    def _calc(self, context, output):
        s, sd, _ = lift_profile(context.get_time(), 1.0, self._duration)
        output.SetFromVector(np.concatenate([self._q_rest + s * self._dq, sd * self._dq]))
