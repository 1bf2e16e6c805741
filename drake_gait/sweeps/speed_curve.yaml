# The speed curve (issue 30): success — held, at least one full turn, within 10 mm — against
# the commanded yaw rate, 0.1 to 0.8 rad/s, each under the headline campaign's tracker noise
# (1 mm, 0.01 rad) with five noise seeds. 66 s each: one turn at 0.1 rad/s. ~1.5 h on 2
# workers. docs/results/speed_curve/plot.py draws the curve from its results.csv.
base: ../scenarios/cylinder.yaml
trials: 30
seed: 20261220
timeout: 1500
overrides:
  sensors.tracker_position_noise: 0.001
  sensors.tracker_angle_noise: 0.01
parameters:
  task.yaw_rate: {grid: [0.1, 0.2, 0.3, 0.4, 0.6, 0.8]}
  seed: {integers: [0, 999999]}
bins: 6
target: 0.0
