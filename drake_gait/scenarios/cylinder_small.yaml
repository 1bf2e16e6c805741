# An object nobody tuned for: r 2.5 cm, 8 cm tall, 0.2 kg, friction 0.7.
# The controller believes its nominal 0.5 kg: the object is 60 % lighter than believed.
object: {shape: cylinder, size: [0.025, 0.08], mass: 0.2, friction: 0.7}
