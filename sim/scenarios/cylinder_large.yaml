# An object nobody tuned for: r 4.5 cm, 14 cm tall, 0.8 kg, friction 1.2.
object: {shape: cylinder, size: [0.045, 0.14], mass: 0.8, friction: 1.2}
