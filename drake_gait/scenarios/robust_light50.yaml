# Beyond the paper: 50 % lighter than believed and a 5 N push.
object: {mass: 0.25}
controller: {object_mass: 0.5}
disturbance:
  - {start: 30.0, end: 35.0, force: [0.0, -5.0, 0.0]}
