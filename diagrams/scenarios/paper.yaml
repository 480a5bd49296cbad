# The paper's case, Sec. IV (the same as the built-in scenario "paper"): figure-8 (Eq. 40),
# Gauss-Markov current (Eq. 36), thruster 1 ramps to 50 % loss from t = 20 s (Eq. 41).
# Every scenario file is loaded over the paper's defaults without the fault (`paper-no-fault`),
# so a file lists only what differs from it.
name: paper
description: "Paper Sec. IV: figure-8, Gauss-Markov current, thruster 1 ramps to 50 % loss from t = 20 s (LMI-designed observer gains)"
faults:
  - {thruster: 1, kind: ramp, start_time: 20.0, loss: 0.5, time_constant: 4.0}
