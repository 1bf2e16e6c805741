# The paper's §6.3 task: a 0.5 kg cylinder (r 3 cm, 10 cm tall) lifted 11 mm and turned about z
# at 0.2 rad/s; 66 s is two full turns.
object:
  shape: cylinder
  size: [0.03, 0.10]
  mass: 0.5
  friction: 1.0
task:
  lift: 0.011
  yaw_rate: 0.2
  duration: 66.0
controller:
  gaits: true
