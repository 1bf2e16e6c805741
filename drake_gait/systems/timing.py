"""TickTimer: the wall time the controller side spends in each control period (issue: real-time).

Each controller system wraps its periodic update in ``timer.measure(context)``. Everything a
tick computes runs inside those updates: the LP (8), the QP (12), the torques and the desired
motion they pull, whichever system's update happens to trigger a (cached) computation first.
The updates of one tick add up to that tick's cost. The output callbacks are not measured on
their own: at a tick they run nested in an update (and are counted there); between ticks only
loggers and monitors pull them, and that is not the controller's work (it would otherwise count
twice, at the tick and again at the logger).

The simulated sensors (the tactile array and the object tracker, sim side: docs/design.md §2) are
computed inside those updates too, when the controller first reads them, but they are the
simulation's stand-ins for hardware that would deliver its reading at no cost to the
controller: each wraps its computation in ``timer.sensing(context)``, whose time is taken out
of the tick and kept apart (:meth:`TickTimer.sensing_summary`).
"""

import time
from collections import defaultdict

import numpy as np


class _Measurement:
    """The context manager of one measured block (a class, not @contextmanager: this is entered
    several times a tick, and a generator-based one costs ~2 µs per use)."""

    __slots__ = ("_timer", "_context", "_start")

    def __init__(self, timer, context):
        self._timer, self._context = timer, context

    def __enter__(self):
        timer = self._timer
        timer._depth += 1
        if timer._depth == 1:
            self._start = timer._clock()
        return self

    def __exit__(self, *exc):
        timer = self._timer
        timer._depth -= 1
        if timer._depth == 0:
            elapsed = timer._clock() - self._start
            tick = timer._tick(self._context)
            timer._seconds[tick] += elapsed - timer._paused
            timer._sensing[tick] += timer._paused
            timer._paused = 0.0
        return False


class _Sensing:
    """A block of sim-side sensing: inside a measured tick, its time is set apart."""

    __slots__ = ("_timer", "_start")

    def __init__(self, timer):
        self._timer = timer

    def __enter__(self):
        self._start = self._timer._clock()
        return self

    def __exit__(self, *exc):
        timer = self._timer
        if timer._depth > 0:
            timer._paused += timer._clock() - self._start
        return False


class TickTimer:
    def __init__(self, period: float, clock=time.perf_counter):
        self._period = period
        self._clock = clock  # seconds, monotonic
        self._seconds = defaultdict(float)
        self._sensing = defaultdict(float)
        self._depth = 0
        self._paused = 0.0
        self._sensing_block = _Sensing(self)

    def _tick(self, context) -> int:
        return int(round(context.get_time() / self._period))

    def measure(self, context) -> _Measurement:
        """A context manager that adds the wall time of the enclosed block to the tick of
        ``context``'s time. Nested blocks (an update evaluating another system's output whose
        computation is itself measured) count once."""
        return _Measurement(self, context)

    def sensing(self) -> _Sensing:
        """A context manager for a simulated sensor's computation: when it runs inside a
        measured block, its time counts as that tick's sensing, not as the controller's."""
        return self._sensing_block

    def tick_ms(self) -> np.ndarray:
        """Milliseconds the controller spent at each tick so far, in tick order."""
        return 1e3 * np.array([self._seconds[k] for k in sorted(self._seconds)])

    def sensing_ms(self) -> np.ndarray:
        """Milliseconds the simulated sensors took inside each tick so far, in tick order."""
        return 1e3 * np.array([self._sensing[k] for k in sorted(self._seconds)])

    def summary(self) -> dict | None:
        """{median, p99, max, ticks} in milliseconds, or None before the first tick."""
        return _summary(self.tick_ms())

    def sensing_summary(self) -> dict | None:
        """:meth:`summary` of the simulated sensors' time inside the ticks."""
        return _summary(self.sensing_ms())


def _summary(ms: np.ndarray) -> dict | None:
    if len(ms) == 0:
        return None
    return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99)),
            "max": float(np.max(ms)), "ticks": int(len(ms))}
