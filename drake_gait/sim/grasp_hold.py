"""The interim joint-space grasp-and-hold: the plant-only baseline of ``drake-gait bench``.

The hand's actuators run Drake's implicit (SAP) joint PD towards a posture that squeezes the
object, lifted along the task's quintic profile. It neither rotates the object nor reads
anything at run time; its two postures come from the sim side's initial grasp, so it is a
baseline, not the paper's controller. Its reference is a Drake ``TrajectorySource`` (C++):
the baseline runs no Python per plant step, so the benchmark's ratio charges the controller
with all of the Python it adds.
"""

import numpy as np
from pydrake.polynomial import Polynomial
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from drake_gait.systems.desired_motion import QUINTIC

HOLD_SQUEEZE = 0.006
"""How deep inside the surface the hold posture's fingertip targets lie (m)."""
HOLD_STIFFNESS = 5.0
"""Joint stiffness of the hold (N·m/rad); damping is 1/20 of it. The baseline's own tuning,
not the scenario's: no scenario runs it, only the benchmark (``diagram.build_hold_diagram``)."""


def hold_reference(q_rest: np.ndarray, q_lifted: np.ndarray, lift_duration: float
                   ) -> TrajectorySource:
    """Desired hand state [q_d, v_d]: from ``q_rest`` to ``q_lifted`` by the lift's quintic
    s(τ) (``desired_motion.QUINTIC``), τ = t / ``lift_duration``, then
    held at ``q_lifted``; v_d is its derivative."""
    q_rest = np.asarray(q_rest, float)
    dq = np.asarray(q_lifted, float) - q_rest
    T = float(lift_duration)
    a3, a4, a5 = QUINTIC
    lift = np.array([[Polynomial([q0, 0.0, 0.0, a3 * d / T**3, a4 * d / T**4, a5 * d / T**5])]
                     for q0, d in zip(q_rest, dq)])
    held = np.array([[Polynomial([q0 + d])] for q0, d in zip(q_rest, dq)])
    # The last piece is evaluated beyond its end too: a constant.
    path = PiecewisePolynomial([lift, held], [0.0, T, T + 1.0])
    return TrajectorySource(path, output_derivative_order=1)
