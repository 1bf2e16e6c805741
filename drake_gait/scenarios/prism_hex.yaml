# An object with edges: a hexagonal prism, its corners on a circle of radius 3.5 cm, 10 cm tall,
# 0.5 kg, turned about z at 0.2 rad/s; 66 s is two full turns. A fingertip crosses an edge of
# 120° every 60° of turn.
object:
  shape: prism
  sides: 6
  size: [0.035, 0.10]
  mass: 0.5
  friction: 1.0
task:
  lift: 0.011
  yaw_rate: 0.2
  duration: 66.0
