# The paper's case in still water.
name: no_current
description: "Paper case without ocean current (Eq. 41 fault on thruster 1)"
current: {kind: none}
faults:
  - {thruster: 1, kind: ramp, start_time: 20.0, loss: 0.5, time_constant: 4.0}
