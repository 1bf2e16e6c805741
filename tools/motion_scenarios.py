"""Writes the commanded-motion scenarios whose waypoints or goals are generated:
``python tools/motion_scenarios.py`` rewrites drake_gait/scenarios/{reversal, circle_tilt,
goals}.yaml. Each file says what it asks for; the numbers are rounded so that the files read."""

import math
from pathlib import Path

import numpy as np

SCENARIOS = Path(__file__).resolve().parent.parent / "drake_gait" / "scenarios"


def _rates_to_waypoints(rates: list[tuple[float, float]], end: float, step: float) -> list:
    """Waypoints every ``step`` s along a yaw that turns at rate r from each (start time, r)."""
    times = np.arange(step, end + 1e-9, step)
    yaw, out, t_prev = 0.0, [], 0.0
    for t in times:
        # integrate the piecewise-constant rate from t_prev to t
        for (t0, r), (t1, _) in zip(rates, rates[1:] + [(math.inf, 0.0)]):
            lo, hi = max(t0, t_prev), min(t1, t)
            if hi > lo:
                yaw += r * (hi - lo)
        out.append({"time": round(float(t), 3), "yaw": round(yaw, 4)})
        t_prev = t
    return out


def _flow(waypoints: list[dict]) -> str:
    return "\n".join("    - {" + ", ".join(f"{k}: {v}" for k, v in w.items()) + "}"
                     for w in waypoints)


def reversal() -> str:
    rates = [(0.0, 0.2), (20.0, 0.0), (25.0, -0.3), (40.0, 0.2)]
    waypoints = _rates_to_waypoints(rates, 70.0, 2.5)
    return ("# Turn, stop, turn back, turn on: +0.2 rad/s for 20 s, still for 5 s, -0.3 rad/s for\n"
            "# 15 s, then +0.2 rad/s (66 s). Waypoints every 2.5 s along that profile (written by\n"
            "# tools/motion_scenarios.py): Drake's spline through them follows it closely, with\n"
            "# its corners smoothed.\n"
            "task:\n  duration: 66.0\n  waypoints:\n" + _flow(waypoints) + "\n")


def circle_tilt() -> str:
    waypoints = []
    for t in np.arange(1.25, 70.0 + 1e-9, 1.25):
        angle = 2 * math.pi * t / 10.0
        waypoints.append({
            "time": round(float(t), 3), "yaw": round(0.2 * t, 4),
            "position": [round(0.005 * (math.cos(angle) - 1.0), 5),
                         round(0.005 * math.sin(angle), 5), 0.0],
            "roll": round(0.08 * math.sin(2 * math.pi * t / 20.0), 4)})
    return ("# Turning at 0.2 rad/s for 66 s while the object circles 5 mm round in x-y every\n"
            "# 10 s and rolls +-0.08 rad every 20 s. Waypoints every 1.25 s (written by\n"
            "# tools/motion_scenarios.py).\n"
            "task:\n  duration: 66.0\n  waypoints:\n" + _flow(waypoints) + "\n")


def goals() -> str:
    rng = np.random.default_rng(30)
    drawn = [round(float(g), 2) for g in rng.uniform(-2 * math.pi, 2 * math.pi, 20)]
    return ("# 20 yaw goals drawn uniformly in [-2 pi, 2 pi] (seed 30, by\n"
            "# tools/motion_scenarios.py), reached in turn: each a rest-to-rest turn peaking at\n"
            "# max_yaw_rate, the next begun once the yaw has stayed within goal_tolerance for\n"
            "# goal_dwell. 280 s: the turns take 220 s at that rate, the dwells 20 s.\n"
            "task:\n  duration: 280.0\n  goal_tolerance: 0.05\n  goal_dwell: 1.0\n"
            "  max_yaw_rate: 0.6\n  goals: [" + ", ".join(str(g) for g in drawn) + "]\n")


if __name__ == "__main__":
    for name, text in (("reversal", reversal()), ("circle_tilt", circle_tilt()),
                       ("goals", goals())):
        (SCENARIOS / f"{name}.yaml").write_text(text)
