"""GaitIndicator with FixValue: only the gaiting finger's marker is shown."""

from pydrake.geometry import Meshcat

from drake_gait.systems.gait_indicator import GaitIndicator, marker_path


def _visible(meshcat, k):
    # msgpack of the property message ends with the boolean value (0xc3 true, 0xc2 false).
    return meshcat._GetPackedProperty(marker_path(k), "visible")[-1] == 0xC3


def test_shows_only_the_gaiting_finger():
    meshcat = Meshcat()
    dut = GaitIndicator(meshcat)
    context = dut.CreateDefaultContext()
    for breaking, time in ((-1.0, 0.0), (2.0, 0.5), (0.0, 0.7), (-1.0, 1.0)):
        context.SetTime(time)
        dut.GetInputPort("breaking_finger").FixValue(context, [breaking])
        dut.ForcedPublish(context)
        for k in range(4):
            assert meshcat.HasPath(marker_path(k))
            assert _visible(meshcat, k) == (k == breaking)
