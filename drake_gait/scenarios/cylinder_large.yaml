# An object nobody tuned for: r 4.5 cm, 14 cm tall, 0.8 kg, friction 1.2.
# The controller believes its nominal 0.5 kg: the object is 60 % heavier than believed.
object: {shape: cylinder, size: [0.045, 0.14], mass: 0.8, friction: 1.2}
