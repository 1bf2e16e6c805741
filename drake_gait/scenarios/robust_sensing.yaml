# Honest sensing at its hardest: the centre of mass 4 mm off the tracked frame (the controller is
# not told), a camera at 60 Hz with 20 ms of latency and 1 mm / 0.01 rad of noise, and each
# tactile sensor 1 mm off (a constant bias).
object: {com_offset: [0.004, 0.0, 0.0]}
sensors:
  tracker_rate: 60.0
  tracker_latency: 0.02
  tracker_position_noise: 0.001
  tracker_angle_noise: 0.01
  tactile_position_bias: 0.001
