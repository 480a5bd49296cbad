# The paper's case in a current twice as strong: Eq. 36 with noise mean -3 m/s^2, so the
# stationary mean speed is -3 / 3 = -1.0 m/s (paper: -0.5 m/s), same direction pi/4.
name: strong_current
description: "Paper case with a Gauss-Markov current of mean 1.0 m/s (twice the paper's)"
current:
  kind: gauss_markov
  gauss_markov: {noise_mean: -3.0, initial_speed: -1.0}
faults:
  - {thruster: 1, kind: ramp, start_time: 20.0, loss: 0.5, time_constant: 4.0}
