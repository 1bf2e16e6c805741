# The paper's Fig. 5a contrast: the manipulation controller alone; the rotation stalls when the
# hand's joints run out of range.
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
  gaits: false
