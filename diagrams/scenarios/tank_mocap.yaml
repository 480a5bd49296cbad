# The paper's case (figure-8, Gauss-Markov current, thruster 1 ramping to 50 % loss from 20 s)
# seen by a tank's optical motion capture instead of an exact pose.
# Sources (shared/design/sensors.md): underwater optical motion capture (e.g. Qualisys) gives about
# 1 mm at 100-200 Hz with 6-7 ms latency reported at 200 Hz; 10 ms is that rounded up for 100 Hz.
# Heading from the same rigid marker body: 0.5 mrad (with ODIN's 0.3 m hull radius, 1 mm of marker
# noise over a marker baseline of about 2 m; shorter baselines give more).
# Thrusters: first-order lag 0.15 s and 400 N/s rate limit (order of a small ROV thruster's
# response, e.g. about 110 ms reported for a Blue Robotics T200; not an ODIN measurement).
name: tank_mocap
description: "Paper case, pose from tank motion capture (100 Hz, 1 mm / 0.5 mrad, 10 ms latency), EKF with current and bias states, thruster lag"
faults:
  - {thruster: 1, kind: ramp, start_time: 20.0, loss: 0.5, time_constant: 4.0}
pose_sensors:
  position: {enabled: true, sample_period: 0.01, latency: 0.01, noise_std: [0.001, 0.001]}
  heading: {enabled: true, sample_period: 0.01, latency: 0.01, noise_std: [0.0005]}
# Estimator: the EKF (nominal ODIN model, no F_hat), not the multi-rate sliding-mode observer.
# Why (60 s runs): the multi-rate observer predicts with the network's F_hat;
# with its sampled gains (L2 = k_v / h of order 10-100 1/s^2 instead of the continuous observer's
# 2310) an F_hat that is wrong during start-up drives the velocity estimate, the network adapts on
# it (on acoustic_10hz it diverged within seconds once the controller gains were lowered). Here,
# designed for 100 Hz (k_p, k_v from 0.07, 0.25 to 0.565, 2.73), it gave x, y errors of 7-25 mm
# and velocity relative RMS 0.1-0.28 over 20 s, against 2-4 mm and 0.03-0.06 for the EKF, which
# is decoupled from the network.
observer_kind: ekf
# The filter is told the sensor's own figures (1 mm, 0.5 mrad). Acceleration noise density (the
# decay/noise trade-off): 0.02 m s^-1.5 on x, y gives a filter bandwidth of about
# sqrt(q / (sigma sqrt(h))) = sqrt(0.02 / 1e-4) = 14 rad/s, fast enough for the current's drag
# change, slow enough that the 1 mm noise enters the velocity estimate at a few mm/s (0.03 gave
# more saturation and total variation for no gain in error; 0.01 raised the error). Yaw 0.3 for
# the fault's unmodelled yaw moment: heading error 3.3 mrad against 4.1 with 0.1 (k = 25); 0.5-1.0
# added chatter without lowering it.
# Augmented states: the current and a body acceleration bias, so the
# prediction carries the 0.5 m/s current's drag instead of leaving it to the noise densities:
# velocity relative RMS [0.031, 0.044] -> [0.008, 0.012] over 20 s. Current density 0.1 m s^-1.5:
# the paper's Gauss-Markov current moves about 0.05 m/s in 0.1 s and 0.12 m/s in 1 s (its
# log). Bias densities [0.05, 0.05, 3.0]: the yaw bias follows the fault's moment (the lost half
# of T1, which varies with T1's command). With the unhedged feed-forward below, 60 s yaw error
# 0.0016 (density 0.2), 0.0014 (0.5), 0.00117 (1.5), 0.00095 (3.0), 0.00082 (5.0), the total
# variation 5,656 -> 5,968 N/s; 3.0 keeps a margin to the bar without chasing noise. (With the
# hedge in the feed-forward a fast bias had raised the yaw error: it rang with the hedge.)
ekf:
  position_noise_std: [0.001, 0.001]
  heading_noise_std: 0.0005
  acceleration_noise_density: [0.02, 0.02, 0.3]
  estimate_current: true
  current_noise_density: [0.1, 0.1]
  estimate_disturbance: true
  disturbance_noise_density: [0.05, 0.05, 3.0]
# The filter's estimate of the force its nominal model lacks (current drag change, bias) is
# subtracted from the controller's force (the network then learns only the rest).
estimator_force_feedforward: disturbance
# Controller: Lambda = 5 (the paper's), k = 25 instead of 40 (velocity gain 2 Lambda + k = 35 1/s
# instead of 50, position gain 275 1/s^2 instead of 425): with k = 40 the thrusters sat at the
# limit 14-18 % of the time (total variation 18,700 N/s); k = 25 halves the total variation with
# the x, y error still inside the bar. Lower Lambda (3-4) raised the x, y error above the bar.
# With the unhedged feed-forward (below) k = 40 gave [0.0008, 0.0007, 0.0011] but 2,176 N/s on
# the worst thruster (health: chattering); k = 30 (yaw bias density 1.5): yaw 0.00105 against
# 0.00117 with k = 25, 1,697 against 1,450 N/s.
controller:
  Lambda: [5.0, 5.0, 5.0]
  k: 25.0
# Reference model natural frequency 1.5 rad/s instead of Eq. 37's 3 (damping 0.8 kept): the
# start-up from (0.05, 0.05) to the path at (0, -2) saturates the lagged thrusters less (at-limit
# 0.062 over 60 s against 0.138 with wn = 3, error [0.0010, 0.0011, 0.0024]); the figure-8 is
# followed with a larger phase lag (the metrics are against the reference, Eq. 26, as in the
# paper).
# hedge_feedforward false: the controller's feed-forward etaR_ddot is the reference model's
# acceleration without the hedge (Johnson & Calise's pseudo-control hedging), the hedge slows
# only the reference's state. With the hedge in the feed-forward (the paper's default) the lag
# shortfall closed a one-period loop command -> hedge -> etaR_ddot -> command of gain -0.8 that
# rang at the controller's Nyquist frequency: 60 s, same everything else, total variation
# 12,568 -> 5,671 N/s (3,184 -> 1,435 per thruster, health ok), error [0.0010, 0.0011, 0.0020]
# -> [0.0009, 0.0008, 0.0014]. The hedge keeps Eq. 37's gain 0.8 and sees the lag's shortfall:
# without the lag in the hedge the thrusters sat at the limit 31 % of 60 s (yaw error 0.011).
reference: {natural_frequency: 1.5, hedge_feedforward: false}
# Thrusters: the issue's 0.15 s lag and 400 N/s (see the header). They had been left out of this
# preset by an earlier tuning commit (its figures were measured without them); restored here.
thruster_dynamics: {enabled: true}
