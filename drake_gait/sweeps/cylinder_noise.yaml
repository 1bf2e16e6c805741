# The paper's cylinder task as the acceptance run has it (66 s, success: not dropped and two
# full turns), under the headline campaign's tracker noise (1 mm, 0.01 rad) with eight noise
# seeds: how often one 66 s run holds, where a single run is a draw. ~20 min on 2 workers.
base: ../scenarios/cylinder.yaml
trials: 8
seed: 20261216
timeout: 900
overrides:
  sensors.tracker_position_noise: 0.001
  sensors.tracker_angle_noise: 0.01
parameters:
  seed: {integers: [0, 999999]}
success_rotation: 12.566370614359172
bins: 2
