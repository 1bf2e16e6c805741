# An object nobody tuned for: horizontal semi-axes 4.2 and 2.8 cm, 0.3 kg, friction 1.1.
# The controller believes its nominal 0.5 kg: the object is 40 % lighter than believed.
object: {shape: ellipsoid, size: [0.042, 0.028, 0.06], mass: 0.3, friction: 1.1}
