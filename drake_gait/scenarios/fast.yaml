# Twice the paper's speed: a constant 0.4 rad/s for 33 s, two full turns.
task:
  yaw_rate: 0.4
  duration: 33.0
