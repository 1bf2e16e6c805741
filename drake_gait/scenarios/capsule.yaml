# An object nobody tuned for: a capsule of radius 2.8 cm, 12 cm tall, 0.6 kg, friction 0.8.
# The controller believes its nominal 0.5 kg: the object is 20 % heavier than believed.
object: {shape: capsule, size: [0.028, 0.064], mass: 0.6, friction: 0.8}
