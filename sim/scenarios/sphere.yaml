# An object nobody tuned for: a 4.5 cm sphere, 0.4 kg, friction 0.9.
object: {shape: sphere, size: [0.045], mass: 0.4, friction: 0.9}
