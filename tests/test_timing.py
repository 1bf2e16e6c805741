"""TickTimer: a tick's time is the controller's, the simulated sensors' apart."""

import time

import pytest

from drake_gait.systems.timing import TickTimer


class _Context:
    def __init__(self, t):
        self._t = t

    def get_time(self):
        return self._t


def _busy(seconds):
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


def test_nested_blocks_count_once_and_sensing_is_set_apart():
    timer = TickTimer(0.002)
    with timer.measure(_Context(0.004)):  # tick 2
        _busy(0.002)
        with timer.measure(_Context(0.004)):  # nested: not counted again
            with timer.sensing():
                _busy(0.003)
            _busy(0.001)
    with timer.sensing():  # outside every tick: neither the controller's nor a tick's sensing
        _busy(0.002)
    with timer.measure(_Context(0.006)):  # tick 3
        _busy(0.001)
    controller, sensing = timer.tick_ms(), timer.sensing_ms()
    assert len(controller) == len(sensing) == 2
    assert controller[0] == pytest.approx(3.0, abs=1.0)
    assert sensing[0] == pytest.approx(3.0, abs=1.0)
    assert controller[1] == pytest.approx(1.0, abs=1.0) and sensing[1] == 0.0
    assert timer.summary()["ticks"] == timer.sensing_summary()["ticks"] == 2


def test_no_tick_no_summary():
    assert TickTimer(0.002).summary() is None and TickTimer(0.002).sensing_summary() is None
