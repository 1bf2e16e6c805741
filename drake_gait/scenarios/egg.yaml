# An object from a mesh: the bundled egg (drake_gait/objects/egg.obj, written by
# tools/make_objects.py), 8.6 cm tall and 6 cm wide, blunt end down, 0.3 kg, friction 0.9,
# turned about z at 0.2 rad/s; 36 s is one full turn.
# The controller believes its nominal 0.5 kg: the object is 40 % lighter than believed.
object:
  shape: mesh
  mesh: ../objects/egg.obj
  scale: 1.0
  size: []
  mass: 0.3
  friction: 0.9
task:
  lift: 0.011
  yaw_rate: 0.2
  duration: 36.0
