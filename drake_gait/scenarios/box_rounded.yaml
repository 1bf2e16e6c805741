# An object with edges: a 6 × 6 × 10 cm box, its edges rounded to 5 mm, 0.4 kg, turned about z
# at 0.2 rad/s; 66 s is two full turns. Each fingertip rolls over a rounded edge once a quarter
# turn, where the surface normal it senses turns 90° within 8 mm of surface.
# The controller believes its nominal 0.5 kg: the object is 20 % lighter than believed.
object:
  shape: box
  size: [0.06, 0.06, 0.10]
  edge_radius: 0.005
  mass: 0.4
  friction: 1.0
task:
  lift: 0.011
  yaw_rate: 0.2
  duration: 66.0
