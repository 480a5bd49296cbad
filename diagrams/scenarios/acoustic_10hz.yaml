# The paper's case (figure-8, Gauss-Markov current, thruster 1 ramping to 50 % loss from 20 s)
# with acoustic positioning and a gyro compass instead of an exact pose.
# Sources (shared/design/sensors.md): LBL/USBL give centimetres to metres, one fix per two-way
# acoustic travel 2R / 1500 m/s plus processing: 10 Hz and 0.1 s latency is a short-range (about
# 75 m) LBL, 2 cm its best-case accuracy. Fibre-optic gyro compass: about 0.1 deg (2 mrad) at
# 50-200 Hz with small latency (20 ms here, one sample).
# Thrusters: first-order lag 0.15 s and 400 N/s rate limit (order of a small ROV thruster's
# response, e.g. about 110 ms reported for a Blue Robotics T200; not an ODIN measurement).
name: acoustic_10hz
description: "Paper case, acoustic position (10 Hz, 2 cm, 0.1 s latency) and gyro heading (50 Hz, 2 mrad, 20 ms), EKF with thruster-loss, Gauss-Markov current and bias states, controller, command filter and reference matched to the sensors, thruster lag"
faults:
  - {thruster: 1, kind: ramp, start_time: 20.0, loss: 0.5, time_constant: 4.0}
pose_sensors:
  position: {enabled: true, sample_period: 0.1, latency: 0.1, noise_std: [0.02, 0.02]}
  heading: {enabled: true, sample_period: 0.02, latency: 0.02, noise_std: [0.002]}
# Session 7 (60 s; figures measured in the README, "Sensing"): seed 0 mean abs error [0.0138,
# 0.0127, 0.0033] (bar [0.015, 0.015, 0.004]), thrust total variation 700 N/s summed (bar 750),
# at the limit 0.068. Over 20 seeds, the median [0.0138, 0.0143, 0.0033] and 719 N/s (worst 747)
# meet every bar; 12 of the 20 seeds meet all of them (x 16, y 13, yaw and effort 20). Session 6:
# [0.0205, 0.0155, 0.0073], 1,246 N/s (seed 0). Session 4: [0.028, 0.023, 0.015], 4,664 N/s.
# What closed the gap: the EKF learns the fault (thruster-loss states, below) and the current's
# noise lies along its direction; the activity saved bought gain. The floor of an estimator of
# the linearised model with this fix and current is 3.9-8.2 mm (diagrams/estimation_floor.py);
# the EKF's estimate alone is 1.04 cm (x) and 0.96 cm (y) off (pose_estimate_mean_abs_error,
# median over the seeds). The single-seed steps quoted below (seed 0) were measured before the
# session's last fix (the loss estimates projected in the stored priors too), which lowered
# the median x over seeds 0-5 from 0.0144 to 0.0141 at the same gains.
# The heading: after the fault the lost half of T1 turns every x, y command change into a yaw
# moment (0.18 N m per N of T1), a 1 Hz disturbance of a few N m; until session 7 the filter did
# not know it and a fast yaw bias state (density 3.0) chased it.
# Estimator: the EKF. The multi-rate sliding-mode observer (gains [0.1, 0.1] to [0.3, 0.6])
# diverged within a few seconds with every controller gain tried: it predicts with the network's
# F_hat, and at 10 Hz its correction is too weak (L2 = k_v / h of order 1-6 1/s^2) to stop a wrong
# F_hat from running the velocity estimate away, which the network then adapts on. The EKF does
# not read F_hat.
observer_kind: ekf
# The filter is told the sensor figures (2 cm, 2 mrad). Current state on (the 0.5 m/s current's
# drag is in the prediction): velocity relative RMS over 20 s [0.14, 0.17] -> [0.05, 0.065]. With
# it the x, y acceleration density drops from 0.05 to 0.01 (the current's fluctuation is in the
# current density 0.05 m s^-1.5 instead; 0.003 changed nothing, lower current and bias densities
# too: x error 0.029-0.039 m). Bias state on (session 5), yaw density 3.0 rad s^-2.5: it carries
# the fault's yaw moment, so the yaw acceleration density drops from 1.0 to 0.03 (a smoother yaw
# rate: 1.0 gave 0.0088 rad and 2,559 N/s with Lambda_psi 5; 0.1 and 0.03 with Lambda_psi 8:
# 0.0058 and 0.0057 rad, 2,251 and 2,214 N/s, no command filter). Without the bias state (with
# the ringing hedge of session 4) the heading was lost after the fault. Session 7: the loss
# states carry the fault, and the bias densities fall to [0.0005, 0.0005, 0.03] (below).
ekf:
  position_noise_std: [0.02, 0.02]
  heading_noise_std: 0.002
  # Session 7 (with the loss states): [0.005, 0.005, 0.01] instead of [0.01, 0.01, 0.03]: over
  # seeds 0-5 (60 s) the median total variation falls 721 -> 671 N/s, x 0.0141 -> 0.0139.
  acceleration_noise_density: [0.005, 0.005, 0.01]
  estimate_current: true
  # Session 6: the current state reverts to the paper's stationary current (-0.5 m/s along pi/4)
  # at the paper's mu = 3 1/s, a Gauss-Markov process as Eq. 36, instead of a random walk that
  # predicts a fluctuation persists; its density 0.22 m s^-1.5 per axis is the paper's held noise
  # (variance 1 per 0.1 s sample, sqrt(0.1) = 0.32 along the current) split on x and y. 20 seeds x
  # 60 s, median (worst): x 0.0244 -> 0.0215 (0.0316 -> 0.0255), y 0.0220 -> 0.0185 (0.0270 ->
  # 0.0225), yaw 0.0073 -> 0.0075, total variation 1,270 -> 1,271 N/s, at the limit 0.120 -> 0.111
  # (0.145 -> 0.148). Random-walk densities tried on seed 0 (0.1, 0.2, 0.3) changed nothing.
  # Session 7 (60 s, seed 0, with the loss states and bias below): 0.22 per axis gave [0.0161,
  # 0.0124, 0.0028] and 821 N/s, 0.15 per axis [0.0168, 0.0127, 0.0025] and 694 N/s, and the
  # noise along the mean current's direction (the paper's current changes speed, not direction),
  # 0.21 along and 0.01 across (0.15 per axis along pi/4), [0.0162, 0.0124, 0.0026] and 674 N/s.
  current_reversion_rate: 3.0
  current_mean: [-0.35355, -0.35355]
  current_noise_axes: mean
  current_noise_density: [0.21, 0.01]
  estimate_disturbance: true
  disturbance_noise_density: [0.0005, 0.0005, 0.03]
  # Session 7: the filter learns the fault. Four states k_i, thrust B (I - K) T_cmd (Eq. 1-5),
  # a random walk. 60 s, seed 0, one change at a time from the session-6 preset: loss states
  # (density 0.1) with the bias unchanged [0.0173, 0.0150, 0.0051], 1,347 N/s; loss 0.05, bias
  # [0.02, 0.02, 0.3] [0.0170, 0.0145, 0.0040], 1,091; loss 0.01, bias [0.0005, 0.0005, 0.1]
  # [0.0162, 0.0124, 0.0031], 828; bias yaw 0.03 [0.0161, 0.0124, 0.0028], 821 N/s. Loss 0.005
  # at Lambda [2.5, 2, 12]: x 0.0155, against 0.0149 at 0.01. Over 20 seeds k_hat_1 at 60 s is
  # 0.50-0.52 (T1's ramp to 0.5), the others at most 0.031 (README). For comparison, a
  # development build told the filter the true delivered thrust:
  # [0.0163, 0.0142, 0.0046], 1,199 N/s with the session-6 densities.
  estimate_thruster_loss: true
  thruster_loss_noise_density: 0.01
# The filter's current-drag force is subtracted from the controller's force (the network learns
# the rest).
estimator_force_feedforward: disturbance
# Controller bandwidth matched to a 10 Hz, 2 cm position fix: Lambda 2 on x, y and k = 6
# (velocity gain 2 Lambda + k = 10 1/s instead of 50; position gain 28 1/s^2 instead of 425):
# each 1.5 cm of estimate error is 0.4 m/s^2, 76 N of command per axis. k = 10 (an earlier
# preset's): error [0.023, 0.019] but at the limit 33 % and 2,150 N/s over 20 s; k = 4: 2,068
# against 2,559 N/s, yaw 0.012 against 0.009; Lambda 1.5 on x, y: x 0.024. Yaw Lambda 12
# (position gain 288 1/s^2, velocity 30 1/s: the tank preset's yaw gains; the heading channel is
# 50 Hz / 2 mrad): 60 s yaw error 0.0088 (Lambda 5), 0.0058 (8), 0.0046 (12) without the filter.
# Command filter (session 5): a first-order low-pass of 0.05 s on each axis of the controller's
# force. Every fix steps the estimate (x: 6.5 mm and 1 cm/s at each 10 Hz fix, 60 % of the
# force's variation falls on the sample after it), and successive steps of noise cancel in the
# filter before they reach the thrusters: total variation 2,251 -> 1,114 N/s (Lambda_psi 8),
# 2,780 -> 1,236 (Lambda_psi 12, with the yaw density 0.1 -> 0.03); the error's cost is yaw
# (0.0058 -> 0.0093, 0.0046 -> 0.0071).
# 0.1 s on x, y: 983 N/s but yaw 0.0115 and 12 % at the limit; 0.2 s: yaw 0.033, 33 % at the
# limit; filtering x, y only (0.1 s) raised the yaw error too (0.0095, 1,606 N/s).
# Session 7 (60 s, seed 0, the filter above with the acceleration densities [0.01, 0.01, 0.03]):
# the lower activity buys gain where the error is. Lambda [2, 2, 12]: [0.0162, 0.0124, 0.0026],
# 674 N/s; [2.5, 2, 12]: [0.0149, 0.0123, 0.0027], 752; [2.5, 1.8, 12]: [0.0149, 0.0125,
# 0.0026], 724; [2.5, 1.8, 10]: [0.0149, 0.0125, 0.0031], 714; [2.75, 1.8, 10]: [0.0145, 0.0125, 0.0032], 756; [2.75, 2, 10]: [0.0145,
# 0.0123, 0.0032], 783. k = 7: [0.0147, 0.0123, 0.0029], 796. A 0.04 s filter on x, y: [0.0149,
# 0.0125, 0.0031], 747. The filter told 2.5 cm instead of 2: [0.0155, 0.0131, 0.0029], 631.
# With the acceleration densities above and the projection fix, over seeds 0-5 (60 s), median:
# Lambda [2.5, 1.8, 10]
# [0.0139, 0.0127, 0.0032], 671 N/s; [2.75, 1.8, 10] (the preset) [0.0136, 0.0127, 0.0032], 709;
# [2.75, 2, 10] (4 seeds) [0.0139, 0.0125, 0.0034], 734.
controller:
  Lambda: [2.75, 1.8, 10.0]
  k: 6.0
  command_filter_time_constant: [0.05, 0.05, 0.05]
# Reference model natural frequency 1.5 rad/s instead of Eq. 37's 3 (damping 0.8 kept): a
# reference slower than this gentle loop; the start-up (0.05, 0.05) to the path at (0, -2) no
# longer saturates for 6 s (mean abs error over the first 3 s [0.07, 0.19] -> [0.03, 0.04] m, 20 s
# runs with the same filter). The figure-8 is followed with a larger phase lag (the metrics are
# against the reference, Eq. 26, as in the paper).
# hedge_feedforward false (session 5): the controller's feed-forward etaR_ddot leaves out the
# hedge, which slows only the reference's state (Johnson & Calise's pseudo-control hedging). With
# the hedge in the feed-forward the lag shortfall closed a one-period loop of gain -0.8 (see
# tank_mocap.yaml): 60 s, the session-4 preset otherwise: total variation 4,664 -> 2,422 N/s,
# error [0.028, 0.023, 0.015] -> [0.027, 0.021, 0.0075]. The hedge still sees the lag's shortfall.
reference: {natural_frequency: 1.5, hedge_feedforward: false}
thruster_dynamics: {enabled: true}
