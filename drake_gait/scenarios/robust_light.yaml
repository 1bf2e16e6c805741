# Paper Fig. 9: the object is 25 % lighter than the controller believes, and a 2 N push.
object: {mass: 0.375}
controller: {object_mass: 0.5}
disturbance:
  - {start: 30.0, end: 35.0, force: [0.0, 2.0, 0.0]}
