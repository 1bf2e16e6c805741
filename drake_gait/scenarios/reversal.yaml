# Turn, stop, turn back, turn on: +0.2 rad/s for 20 s, still for 5 s, -0.3 rad/s for
# 15 s, then +0.2 rad/s (66 s). Waypoints every 2.5 s along that profile (written by
# tools/motion_scenarios.py): Drake's spline through them follows it closely, with
# its corners smoothed.
task:
  duration: 66.0
  waypoints:
    - {time: 2.5, yaw: 0.5}
    - {time: 5.0, yaw: 1.0}
    - {time: 7.5, yaw: 1.5}
    - {time: 10.0, yaw: 2.0}
    - {time: 12.5, yaw: 2.5}
    - {time: 15.0, yaw: 3.0}
    - {time: 17.5, yaw: 3.5}
    - {time: 20.0, yaw: 4.0}
    - {time: 22.5, yaw: 4.0}
    - {time: 25.0, yaw: 4.0}
    - {time: 27.5, yaw: 3.25}
    - {time: 30.0, yaw: 2.5}
    - {time: 32.5, yaw: 1.75}
    - {time: 35.0, yaw: 1.0}
    - {time: 37.5, yaw: 0.25}
    - {time: 40.0, yaw: -0.5}
    - {time: 42.5, yaw: 0.0}
    - {time: 45.0, yaw: 0.5}
    - {time: 47.5, yaw: 1.0}
    - {time: 50.0, yaw: 1.5}
    - {time: 52.5, yaw: 2.0}
    - {time: 55.0, yaw: 2.5}
    - {time: 57.5, yaw: 3.0}
    - {time: 60.0, yaw: 3.5}
    - {time: 62.5, yaw: 4.0}
    - {time: 65.0, yaw: 4.5}
    - {time: 67.5, yaw: 5.0}
    - {time: 70.0, yaw: 5.5}
