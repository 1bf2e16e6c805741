# What moves the speed cap: the `fast` scenario (0.4 rad/s for 33 s, two turns) under the
# headline campaign's tracker noise, with five settings of the relocations' knobs, two noise
# seeds each. Run from this directory's parent's parent:
#   drake-gait sweep docs/results/fast_knobs/spec.yaml --out out/fast_knobs
# success_rotation 12 rad is a marker only (two turns are 12.57 rad): none reached it.
base: ../../../drake_gait/scenarios/fast.yaml
trials: 10
seed: 5
timeout: 3000
overrides:
  sensors.tracker_position_noise: 0.001
  sensors.tracker_angle_noise: 0.01
parameters:
  controller: {grid: [{gait_lp: {clearance_braking: 0.05}}, {gait_lp: {clearance_braking: 0.2}}, {gait_lp: {sigma: 0.012}}, {gait_lp: {sigma: 0.012, clearance_braking: 0.2}}, {quality: {release_time: 0.05, min_hold_time: 0.1}}]}
  seed: {integers: [0, 999999]}
success_rotation: 12.0
target: 0.0
