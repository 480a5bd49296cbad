# The paper's path and current; thrusters 1 and 2 both lose half their thrust in the Eq. 41 ramp
# from t = 20 s (the paper's fault on two thrusters at once).
name: two_thrusters_partial
description: "Paper path and current; thrusters 1 and 2 ramp to 50 % loss from t = 20 s"
faults:
  - {thruster: 1, kind: ramp, start_time: 20.0, loss: 0.5, time_constant: 4.0}
  - {thruster: 2, kind: ramp, start_time: 20.0, loss: 0.5, time_constant: 4.0}
