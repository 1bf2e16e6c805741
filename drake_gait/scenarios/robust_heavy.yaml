# Paper Fig. 9: the object is 25 % heavier than the controller believes, and a 2 N push.
object: {mass: 0.625}
controller: {object_mass: 0.5}
disturbance:
  - {start: 30.0, end: 35.0, force: [2.0, 0.0, 0.0]}
