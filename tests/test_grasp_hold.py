"""The plant-only baseline's reference: the lift's quintic between the two hold postures."""

import numpy as np
import pytest

from drake_gait.sim.grasp_hold import hold_reference
from drake_gait.systems.desired_motion import lift_profile


@pytest.mark.parametrize("t", [0.0, 0.37, 0.75, 1.5, 4.0])
def test_hold_reference_follows_the_lift_profile(t):
    q_rest = np.linspace(0.1, 1.2, 12)
    q_lifted = q_rest + np.linspace(-0.05, 0.08, 12)
    source = hold_reference(q_rest, q_lifted, 1.5)
    context = source.CreateDefaultContext()
    context.SetTime(t)
    x = source.get_output_port().Eval(context)
    s, s_dot, _ = lift_profile(t, 1.0, 1.5)
    np.testing.assert_allclose(x[:12], q_rest + s * (q_lifted - q_rest), rtol=0, atol=1e-12)
    np.testing.assert_allclose(x[12:], s_dot * (q_lifted - q_rest), rtol=0, atol=1e-12)
