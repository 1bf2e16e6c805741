import pytest
from pydrake.systems.framework import DiagramBuilder

from drake_gait.bench import BENCH_POSTURE, tactile_toward_axis
from drake_gait.hand import HandModel
from drake_gait.scenario import load_scenario
from drake_gait.sim.world import add_world


@pytest.fixture(scope="session")
def cylinder_world():
    """The default (paper) scenario's world, its builder already holding plant and scene graph."""
    builder = DiagramBuilder()
    world = add_world(builder, load_scenario())
    return world


@pytest.fixture(scope="module")
def hand():
    """A HandModel of the test module's own (it holds state: ``hand.update(q)``)."""
    return HandModel()


@pytest.fixture(scope="module")
def p_TC(hand):
    """Each fingertip's contact at BENCH_POSTURE, towards the cylinder's axis (12,)."""
    return tactile_toward_axis(hand, BENCH_POSTURE)
