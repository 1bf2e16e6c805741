# The headline robustness campaign: the paper's cylinder (§6.3) with the object's mass up to
# 50 % off what the controller believes (the paper's Fig. 9), any friction from 0.6 to 1.2, a
# push of up to 5 N in a random horizontal direction for 5 s at a random time after the lift,
# and a noisy tracker (1 mm, 0.01 rad). Success: never dropped and one full turn.
#
# 36 s: the yaw turns at 0.2 rad/s from t = 0, so one turn (2π rad) is due at 31.4 s; the lift
# takes the first 1 s and the rest is margin for the object lagging its command. A trial runs
# ~1.5 min of wall time on one core; 100 trials on 2 workers take ~80 min, now that 99 of them
# hold the whole 36 s (77 min measured).
base: ../scenarios/cylinder.yaml
trials: 100
seed: 20260801
timeout: 600
overrides:
  task.duration: 36.0
  sensors.tracker_position_noise: 0.001
  sensors.tracker_angle_noise: 0.01
parameters:
  mass_error: {uniform: [-0.5, 0.5]}
  object.friction: {uniform: [0.6, 1.2]}
  push.force: {uniform: [0.0, 5.0]}
  push.start: {uniform: [1.0, 31.0]}   # after the lift, and over by the end of the run
  push.duration: 5.0
  seed: {integers: [0, 999999]}
success_rotation: 6.283185307179586
target: 0.95
bins: 5
heatmap: [mass_error, push.force]
