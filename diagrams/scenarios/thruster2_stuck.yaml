# The paper's path and current; thruster 2 sticks at +30 N from t = 30 s, whatever it is commanded.
name: thruster2_stuck
description: "Paper path and current; thruster 2 stuck at +30 N from t = 30 s"
faults:
  - {thruster: 2, kind: stuck, start_time: 30.0, stuck_value: 30.0}
