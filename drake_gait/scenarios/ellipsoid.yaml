# The paper's Fig. 6 object: an ellipsoid (semi-axes 3.5 x 3 x 5 cm), the same controller.
object:
  shape: ellipsoid
  size: [0.035, 0.03, 0.05]
  mass: 0.5
  friction: 1.0
task:
  lift: 0.011
  yaw_rate: 0.2
  duration: 66.0
controller:
  gaits: true
