import pytest
from pydrake.systems.framework import DiagramBuilder

from drake_gait.scenario import load_scenario
from drake_gait.world import add_world


@pytest.fixture(scope="session")
def cylinder_world():
    """The default (paper) scenario's world, its builder already holding plant and scene graph."""
    builder = DiagramBuilder()
    world = add_world(builder, load_scenario())
    return world
