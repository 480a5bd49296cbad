# The paper's case with a current that turns round: its direction (pi/4 in Eq. 36) turns at
# pi/20 rad/s from t = 20 s to t = 40 s, half a turn, and then holds (5 pi/4).
name: turning_current
description: "Paper case; the current's direction turns by pi between 20 s and 40 s"
current:
  kind: gauss_markov
  turning: {rate: 0.15707963267948966, start_time: 20.0, end_time: 40.0}
faults:
  - {thruster: 1, kind: ramp, start_time: 20.0, loss: 0.5, time_constant: 4.0}
