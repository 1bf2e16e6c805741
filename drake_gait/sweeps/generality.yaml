# The generality campaign (issue: campaigns at scale): every supported shape, the edged and the
# mesh ones included, at any size the hand takes, any mass from 0.2 to 0.8 kg against a
# believed 0.5 kg, any friction from 0.6 to 1.2, its centre of mass up to 5 mm off; a tracker
# with 1 mm / 0.01 rad of noise, 0-30 ms late, noisy and biased tactile sensors; a push of up
# to 5 N; and a motion: a spin, a reversal or yaw goals, at 0.1-0.4 rad/s. Latin-hypercube
# sampling, so that each shape and each motion gets its share of the 100 trials.
#
# Success: held, within 10 mm, and the motion tracked: within 0.05 rad of the desired
# orientation after the lift, or, with goals, every goal reached. 36 s a trial.
base: ../scenarios/cylinder.yaml
trials: 100
seed: 20261221
timeout: 900
sampling: latin
overrides:
  task.duration: 36.0
  sensors.tracker_position_noise: 0.001
  sensors.tracker_angle_noise: 0.01
parameters:
  object_from: {choice: [cylinder, sphere, capsule, ellipsoid, box_rounded, box_sharp,
                         prism_hex, bottle, egg]}
  size_fraction: {uniform: [0.0, 1.0]}
  mass_error: {uniform: [-0.6, 0.6]}
  object.friction: {uniform: [0.6, 1.2]}
  com_offset: {uniform: [0.0, 0.005]}
  sensors.tracker_latency: {uniform: [0.0, 0.03]}
  sensors.tactile_force_noise: {uniform: [0.0, 0.05]}
  sensors.tactile_position_noise: {uniform: [0.0, 0.001]}
  sensors.tactile_position_bias: {uniform: [0.0, 0.001]}
  push.force: {uniform: [0.0, 5.0]}
  push.start: {uniform: [1.0, 31.0]}
  push.duration: 5.0
  motion: {choice: [spin, reversal, goals]}
  motion.rate: {uniform: [0.1, 0.4]}
  seed: {integers: [0, 999999]}
success_rotation: 0.0
success_orientation_error: 0.05
target: 0.9
bins: 4
heatmap: [object_from, motion]
