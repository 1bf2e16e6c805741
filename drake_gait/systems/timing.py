"""TickTimer: the wall time the controller side spends in each control period (issue: real-time).

Every controller system wraps its callbacks in ``timer.measure(context)``; the times of all
callbacks at the same control tick add up to that tick's cost, whichever system happened to
trigger the (cached) computation of the others.
"""

import time
from collections import defaultdict
from contextlib import contextmanager

import numpy as np


class TickTimer:
    def __init__(self, period: float):
        self._period = period
        self._seconds = defaultdict(float)
        self._depth = 0

    @contextmanager
    def measure(self, context):
        """Adds the wall time of the enclosed block to the tick of ``context``'s time. Nested
        blocks (a callback evaluating another system's output) count once."""
        self._depth += 1
        start = time.perf_counter()
        try:
            yield
        finally:
            self._depth -= 1
            if self._depth == 0:
                tick = int(round(context.get_time() / self._period))
                self._seconds[tick] += time.perf_counter() - start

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
