# 20 yaw goals drawn uniformly in [-2 pi, 2 pi] (seed 30, by
# tools/motion_scenarios.py), reached in turn: each a rest-to-rest turn peaking at
# max_yaw_rate, the next begun once the yaw has stayed within goal_tolerance for
# goal_dwell. 280 s: the turns take 220 s at that rate, the dwells 20 s.
task:
  duration: 280.0
  goal_tolerance: 0.05
  goal_dwell: 1.0
  max_yaw_rate: 0.6
  goals: [-3.32, -0.89, -5.12, 1.16, 3.55, 4.62, -2.18, -4.91, -1.27, 1.15, -3.14, 1.81, 5.06, -1.37, -0.26, 3.36, 1.4, 3.06, 0.09, 4.81]
