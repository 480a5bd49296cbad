# The paper's case (figure-8, Gauss-Markov current, Eq. 41 ramp on thruster 1) with a poor velocity
# log for the controllers that feed back measured velocity (pid, lqr, rnn_measured_velocity):
# noise, a bias, random lost samples and two dropouts, the last good sample held meanwhile.
# The paper's controller (adaptive_rnn) never reads it: it uses the observer on the exact pose.
name: noisy_velocity
description: "Paper case; velocity log with noise, bias, 5 % lost samples and dropouts at 25-28 s and 40-41 s"
faults:
  - {thruster: 1, kind: ramp, start_time: 20.0, loss: 0.5, time_constant: 4.0}
velocity_sensor:
  sample_period: 0.01
  noise_std: [0.02, 0.02, 0.01]
  bias: [0.01, -0.01, 0.002]
  dropout_probability: 0.05
  dropouts:
    - {start_time: 25.0, end_time: 28.0}
    - {start_time: 40.0, end_time: 41.0}
  dropout_mode: hold
