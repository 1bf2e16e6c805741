"""TickTimer: a tick's time is the controller's, the simulated sensors' apart."""

import numpy as np

from drake_gait.systems.timing import TickTimer


class _Context:
    def __init__(self, t):
        self._t = t

    def get_time(self):
        return self._t


class _Clock:
    """A clock that moves only when told to."""

    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now

    def advance(self, seconds):
        self.now += seconds


def test_nested_blocks_count_once_and_sensing_is_set_apart():
    clock = _Clock()
    timer = TickTimer(0.002, clock)
    with timer.measure(_Context(0.004)):  # tick 2
        clock.advance(0.002)
        with timer.measure(_Context(0.004)):  # nested: not counted again
            with timer.sensing():
                clock.advance(0.003)
            clock.advance(0.001)
    with timer.sensing():  # outside every tick: neither the controller's nor a tick's sensing
        clock.advance(0.002)
    with timer.measure(_Context(0.006)):  # tick 3
        clock.advance(0.001)
    np.testing.assert_allclose(timer.tick_ms(), [3.0, 1.0], rtol=1e-12)
    np.testing.assert_allclose(timer.sensing_ms(), [3.0, 0.0], rtol=1e-12)
    assert timer.summary()["ticks"] == timer.sensing_summary()["ticks"] == 2
    assert timer.summary()["max"] == timer.tick_ms()[0]


def test_no_tick_no_summary():
    assert TickTimer(0.002).summary() is None and TickTimer(0.002).sensing_summary() is None
