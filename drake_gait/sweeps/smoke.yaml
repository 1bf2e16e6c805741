# A 3-trial sweep of 2 s runs of the paper's cylinder, for the tests: every kind of parameter
# the headline sweep varies, at a scale that finishes in seconds. 2 s at 0.2 rad/s is 0.4 rad
# of desired yaw, so success here is three quarters of that.
base: ../scenarios/cylinder.yaml
trials: 3
seed: 1
timeout: 120
overrides:
  task.duration: 2.0
  sensors.tracker_position_noise: 0.001
  sensors.tracker_angle_noise: 0.01
parameters:
  mass_error: {uniform: [-0.2, 0.2]}
  object.friction: {uniform: [0.8, 1.2]}
  push.force: {uniform: [0.0, 2.0]}
  push.start: {uniform: [1.0, 1.5]}
  push.duration: 0.5
  seed: {integers: [0, 999999]}
success_rotation: 0.3
target: 0.5
bins: 2
heatmap: [mass_error, push.force]
