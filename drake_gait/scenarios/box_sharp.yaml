# An object with sharp edges: a 5.5 × 6.5 × 10 cm box, 0.4 kg, turned about z at 0.2 rad/s; 36 s
# is one full turn. On an edge the surface normal is undefined: a fingertip there touches a line.
# The controller believes its nominal 0.5 kg: the object is 20 % lighter than believed.
object:
  shape: box
  size: [0.055, 0.065, 0.10]
  mass: 0.4
  friction: 1.0
task:
  lift: 0.011
  yaw_rate: 0.2
  duration: 36.0
