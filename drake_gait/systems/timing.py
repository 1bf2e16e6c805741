"""TickTimer: the wall time the controller side spends in each control period (issue: real-time).

Each controller system wraps its periodic update in ``timer.measure(context)``. Everything a
tick computes runs inside those updates: the tactile reading, the tracked pose and the desired
motion they pull, the LP (8), the QP (12) and the torques, whichever system's update happens to
trigger a (cached) computation first. The updates of one tick add up to that tick's cost. The
output callbacks are not measured on their own: at a tick they run nested in an update (and
are counted there); between ticks only loggers and monitors pull them, and that is not the
controller's work (it would otherwise count twice, at the tick and again at the logger).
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
            self._start = time.perf_counter()
        return self

    def __exit__(self, *exc):
        timer = self._timer
        timer._depth -= 1
        if timer._depth == 0:
            elapsed = time.perf_counter() - self._start
            tick = int(round(self._context.get_time() / timer._period))
            timer._seconds[tick] += elapsed
        return False


class TickTimer:
    def __init__(self, period: float):
        self._period = period
        self._seconds = defaultdict(float)
        self._depth = 0

    def measure(self, context) -> _Measurement:
        """A context manager that adds the wall time of the enclosed block to the tick of
        ``context``'s time. Nested blocks (an update evaluating another system's output whose
        computation is itself measured) count once."""
        return _Measurement(self, context)

    def tick_ms(self) -> np.ndarray:
        """Milliseconds spent at each tick so far, in tick order."""
        return 1e3 * np.array([self._seconds[k] for k in sorted(self._seconds)])

    def summary(self) -> dict | None:
        """{median, p99, max} in milliseconds, or None before the first tick."""
        ms = self.tick_ms()
        if len(ms) == 0:
            return None
        return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99)),
                "max": float(np.max(ms)), "ticks": int(len(ms))}
