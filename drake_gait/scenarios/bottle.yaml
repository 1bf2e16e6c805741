# An object from a mesh: the bundled bottle (drake_gait/objects/bottle.obj, written by
# tools/make_objects.py), 12 cm tall, a body of radius 3.2 cm, 0.4 kg, held at its centroid's
# height and turned about z at 0.2 rad/s; 36 s is one full turn.
# The controller believes its nominal 0.5 kg: the object is 20 % lighter than believed.
object:
  shape: mesh
  mesh: ../objects/bottle.obj
  scale: 1.0
  size: []
  mass: 0.4
  friction: 1.0
task:
  lift: 0.011
  yaw_rate: 0.2
  duration: 36.0
