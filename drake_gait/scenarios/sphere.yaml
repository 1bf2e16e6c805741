# An object nobody tuned for: a 4.5 cm sphere, 0.4 kg, friction 0.9.
# The controller believes its nominal 0.5 kg: the object is 20 % lighter than believed.
object: {shape: sphere, size: [0.045], mass: 0.4, friction: 0.9}
