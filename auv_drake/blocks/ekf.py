"""An extended Kalman filter with the nominal ODIN model as a Drake system.

The estimator a practitioner would try first: the vehicle model of Eq. 1 with no current and no
fault, driven by the commanded thrust, corrected by the position and heading channels of
``SENSOR_INTERFACE`` (each with its own clock and latency). It sits in the observer slot beside the
paper's sliding-mode observer and reads the same measurements, but not the network's F_hat: the
unmodelled current drag and the fault are left to the process noise (see
``ExtendedKalmanFilterConfig.acceleration_noise_density``), unless augmented states estimate them
(``estimate_current``, ``estimate_disturbance``, ``estimate_thruster_loss``).

The filter's arithmetic lives in ``auv_drake.model``: the nominal model in ``ekf_model``, its
compiled prediction and correction in ``ekf_kernels``, and the update (the bookkeeping of the
history and the log, the replay of delayed fixes) in ``ekf_history``, one compiled call for one
vehicle or a stack. This module is the filter's configuration and the LeafSystem (one vehicle,
or N in one block for ``auv_drake.simulation.batch``) that hands its discrete state to that
update. A test can drive the very same update with a linear model (:class:`ExtendedKalmanFilter`
takes an optional ``model``; the update then runs as Python).
"""

# No `from __future__ import annotations`: yaml_load_typed needs real type hints on the configs.
import dataclasses
import math
from typing import List, Optional

import numpy as np
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from auv_drake.blocks.pose_sensor import MEASUREMENT_INPUTS
from auv_drake.blocks.stacked import batch_rows, check_batch_size
from auv_drake.model.validation import (
    MAX_FREQUENCY, MAX_NOISE, MAX_PERIOD, MAX_SPEED, MAX_TIME, MIN_NOISE, MIN_PERIOD, check_bool,
    check_choice, check_config, check_history_rows, check_number, check_vector)
from auv_drake.model.ekf_model import (
    BOOKKEEPING_SIZE, DROPPED, HEADING_CHANNEL, HISTORY_SIZE, LOG_ROW_SIZE, LOG_SIZE,
    MAX_BATCH_HISTORY_FLOATS, POSITION_CHANNEL, T_LAST, NominalOdinModel, extrapolate,
    history_floats, history_row_layout, max_batch_size, world_velocity)
from auv_drake.model.thruster_layout import default_num_thrusters
from auv_drake.model.vehicle import VehicleConfig

#: The axes ExtendedKalmanFilterConfig.current_noise_density may be given in.
CURRENT_NOISE_AXES = ("world", "mean")

#: The shortest history ``history_length: null`` (the default) keeps, s: it covers the acoustic
#: preset's 0.1 s latency plus a 0.1 s sample period with margin.
DEFAULT_HISTORY_LENGTH = 0.5
#: What the default history keeps beyond the largest latency and one prediction period, s.
HISTORY_LATENCY_MARGIN = 0.1


@dataclasses.dataclass
class ExtendedKalmanFilterConfig:
    """Tuning of :class:`ExtendedKalmanFilter`; loadable with ``yaml_load_typed``.

    Process noise is continuous-time white noise on the state derivative, Q_c = diag(pose_noise_
    density^2, acceleration_noise_density^2, ...) (``process_noise_density_matrix``), discretised
    as Q_c dt over a prediction of length dt. The nominal model has no current and no fault, so
    these densities must absorb both; the default reflects their size on the paper's case (see the
    field comments). ``estimate_current``, ``estimate_disturbance`` and ``estimate_thruster_loss``
    add states for them instead (x = [eta, nu, (V_c), (b), (k)]), so the prediction between fixes
    carries the current's drag, a slowly varying force and the thrusters' losses.

    ``validate()`` raises ValueError naming the field.
    """

    # Period of the filter's discrete update (prediction, then the corrections), s (> 0). The
    # controller's period, so the thrust command read at t_k is the one held over [t_(k-1), t_k).
    prediction_period: float = 0.01
    # Spectral density (square root) of the white acceleration noise on [u_dot, v_dot, r_dot]
    # (body frame), in m/s^2/sqrt(Hz) = m s^(-3/2), m s^(-3/2), rad s^(-3/2) (>= 0). Sized on the
    # unmodelled accelerations of the paper's case: the current's drag change (a 0.5 m/s current,
    # 72.5 kg/m quadratic drag, 182 kg: of order 0.1 m/s^2), a 50 % loss of one thruster (up to
    # 50 N * 0.71 / 182 kg = 0.2 m/s^2 and 50 N * 0.356 m / 5.72 kg m^2 = 3 rad/s^2 at full
    # thrust), varying over about a second: density ~ magnitude * sqrt(1 s).
    acceleration_noise_density: List[float] = dataclasses.field(
        default_factory=lambda: [0.2, 0.2, 0.5])
    # Spectral density (square root) of a random walk on the pose [x, y, psi], m/sqrt(s),
    # m/sqrt(s), rad/sqrt(s) (>= 0). 0: the pose follows the kinematics exactly.
    pose_noise_density: List[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])
    # Standard deviation of the position measurement noise the filter assumes, [x, y], m (> 0).
    # Default: 5 mm, a good acoustic or optical fix; set it to the sensor's figure.
    position_noise_std: List[float] = dataclasses.field(default_factory=lambda: [0.005, 0.005])
    # Standard deviation of the heading measurement noise the filter assumes, rad (> 0). Default:
    # 2 mrad, a fibre-optic gyro compass (docs/sensors.md).
    heading_noise_std: float = 0.002
    # Diagonal of the initial covariance P(0): m^2, m^2, rad^2, (m/s)^2, (m/s)^2, (rad/s)^2 (> 0).
    # The pose entries are replaced by the measurement variance when a channel initialises the
    # estimate from its first measurement. Velocity: 0.5 m/s, 0.5 rad/s standard deviation.
    initial_covariance_diagonal: List[float] = dataclasses.field(
        default_factory=lambda: [1.0, 1.0, 1.0, 0.25, 0.25, 0.25])
    # Initial estimate [x, y, psi, u, v, r] (m, m, rad, m/s, m/s, rad/s), valid at the first update.
    initial_estimate: List[float] = dataclasses.field(default_factory=lambda: [0.0] * 6)
    # True: the first measurement of each channel sets those pose components (and their
    # covariance, to the measurement variance, uncorrelated) instead of correcting the prior.
    initialize_from_first_measurement: bool = True
    # How far back (s) the filter keeps its history for latency: a measurement taken more than
    # this before the current update is dropped (and counted). >= prediction_period, because a
    # consumer sees a measurement one update after its delivery. null (the default): long enough
    # for the pose sensors' latencies, max(DEFAULT_HISTORY_LENGTH (0.5 s), the largest latency
    # + prediction_period + HISTORY_LATENCY_MARGIN (0.1 s)) (``for_latency``; 0.5 s without it).
    history_length: Optional[float] = None
    # Augmented states (default off: the 6-state filter above). True: two more states, the world
    # current [V_cx, V_cy] (m/s), entering the model's drag through nu_r = nu - J(psi)^T V_c as in
    # the plant (Eq. 1), a random walk of density ``current_noise_density``. With it the
    # prediction between fixes carries the current's drag instead of leaving it to the
    # acceleration noise (which otherwise shows as a lag, a bias, under a current).
    estimate_current: bool = False
    # Spectral density (square root) of the current's random walk, [x, y], m s^(-3/2) (>= 0).
    # Default: the paper's Gauss-Markov current changes by about 0.1-0.2 m/s over 10 s.
    current_noise_density: List[float] = dataclasses.field(default_factory=lambda: [0.05, 0.05])
    # The axes of current_noise_density: "world" ([x, y]) or "mean" ([along, across] the
    # direction of current_mean, which must then be nonzero): a current that changes speed along
    # a fixed direction, as the paper's (Eq. 36), has little noise across it.
    current_noise_axes: str = "world"
    # Standard deviation of the initial current estimate (0), m/s (> 0): the paper's 0.5 m/s.
    current_initial_std: float = 0.5
    # Mean reversion of the current state, 1/s (>= 0): 0 (default) is the random walk above;
    # mu > 0 makes it the Gauss-Markov process of Eq. 36 per axis, V_c_dot = -mu (V_c -
    # current_mean) + noise, which forgets a fluctuation as the paper's current does (mu = 3)
    # instead of predicting that it persists. For a site whose current statistics are known. Like
    # the other current fields, unused without estimate_current (so that a sweep may switch the
    # current state off on a preset that sets it). At most 1 / prediction_period: the
    # prediction's RK4 step would be unstable beyond.
    current_reversion_rate: float = 0.0
    # The mean current the state reverts to, [x, y] world, m/s (with current_reversion_rate > 0;
    # the paper's: -0.5 m/s along pi/4, i.e. [-0.354, -0.354]); its direction is also the "along"
    # axis of current_noise_axes "mean" (at any reversion rate).
    current_mean: List[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0])
    # True: three more states, a body-frame acceleration bias [b_u, b_v, b_r] (m/s^2, m/s^2,
    # rad/s^2) added to nu_dot, a random walk of density ``disturbance_noise_density``: what the
    # model misses besides the current (a thruster's loss of effectiveness, a model error).
    estimate_disturbance: bool = False
    # Spectral density (square root) of the bias's random walk, m s^(-5/2), m s^(-5/2),
    # rad s^(-5/2) (>= 0). Default: a 50 % loss of one thruster (0.2 m/s^2, 3 rad/s^2 at full
    # thrust) building up over a few seconds.
    disturbance_noise_density: List[float] = dataclasses.field(
        default_factory=lambda: [0.05, 0.05, 0.5])
    # Standard deviation of the initial bias estimate (0), m/s^2, m/s^2, rad/s^2 (> 0).
    disturbance_initial_std: List[float] = dataclasses.field(
        default_factory=lambda: [0.1, 0.1, 1.0])
    # True: n more states (one per thruster, n = B's columns), each thruster's loss of effectiveness
    # k_i (the paper's fault model tau = B (I - K) u, Eq. 1-5: k_i = 0 healthy, 1 dead), a random
    # walk of density ``thruster_loss_noise_density``, so the prediction is driven by B (I - K_hat)
    # T_cmd instead of the commanded thrust: the filter learns the fault, which the bias states only
    # follow (their force does not scale with the command). The estimate is projected onto [0, 1]
    # (and its variance capped at 1) after every prediction and correction, the stored history
    # included (NominalOdinModel.project), and published on ``effectiveness_estimate``.
    estimate_thruster_loss: bool = False
    # Spectral density (square root) of each loss's random walk, 1/sqrt(s) (>= 0). Default: the
    # paper's ramp to 0.5 with a 4 s time constant (Eq. 41), 0.12/s at its steepest: a standard
    # deviation of 0.2 grows in 4 s.
    thruster_loss_noise_density: float = 0.1
    # Standard deviation of the initial loss estimate (0), (> 0): small, a healthy vehicle.
    thruster_loss_initial_std: float = 0.02

    def validate(self, key: str = "ExtendedKalmanFilterConfig"):
        """Raises ValueError naming the field (``<key>.<field>``) if a value is out of range."""
        name = key
        check_number(f"{name}.prediction_period", self.prediction_period, 0, strict=True,
                     floor=MIN_PERIOD, ceiling=MAX_PERIOD)
        # Noise figures enter squared or inverted: each within [MIN_NOISE, MAX_NOISE] where it
        # must be > 0, below MAX_NOISE where 0 is allowed (1e308 overflowed at the build).
        noise = dict(ceiling=MAX_NOISE)
        positive_noise = dict(strict=True, floor=MIN_NOISE, ceiling=MAX_NOISE)
        check_vector(f"{name}.acceleration_noise_density", self.acceleration_noise_density, 3,
                     minimum=0.0, **noise)
        check_vector(f"{name}.pose_noise_density", self.pose_noise_density, 3, minimum=0.0,
                     **noise)
        check_vector(f"{name}.position_noise_std", self.position_noise_std, 2, minimum=0.0,
                     **positive_noise)
        check_number(f"{name}.heading_noise_std", self.heading_noise_std, 0.0, **positive_noise)
        check_vector(f"{name}.initial_covariance_diagonal", self.initial_covariance_diagonal, 6,
                     minimum=0.0, strict=True, floor=MIN_NOISE ** 2, ceiling=MAX_NOISE ** 2)
        check_vector(f"{name}.initial_estimate", self.initial_estimate, 6, minimum=-MAX_NOISE,
                     maximum=MAX_NOISE)
        check_bool(f"{name}.initialize_from_first_measurement",
                   self.initialize_from_first_measurement)
        if self.history_length is not None:
            check_number(f"{name}.history_length", self.history_length, 0.0, ceiling=MAX_TIME)
        if not self.history_seconds() >= self.prediction_period:
            raise ValueError(
                f"{name}.history_length must be >= prediction_period ({self.prediction_period} s): "
                f"a measurement is seen one update after its delivery, got "
                f"{self.history_seconds()}")
        check_history_rows(name, self.history_seconds(), self.prediction_period,
                           history_row_layout(self.state_size())[0])
        check_bool(f"{name}.estimate_current", self.estimate_current)
        check_vector(f"{name}.current_noise_density", self.current_noise_density, 2, minimum=0.0,
                     **noise)
        check_number(f"{name}.current_initial_std", self.current_initial_std, 0.0,
                     **positive_noise)
        check_number(f"{name}.current_reversion_rate", self.current_reversion_rate, 0.0,
                     ceiling=MAX_FREQUENCY)
        if self.current_reversion_rate * self.prediction_period > 1.0:
            raise ValueError(
                f"{name}.current_reversion_rate must be <= 1 / prediction_period "
                f"({1.0 / self.prediction_period:g} 1/s): the prediction's RK4 step of "
                f"{self.prediction_period:g} s is unstable for a faster reversion, got "
                f"{self.current_reversion_rate!r}")
        check_vector(f"{name}.current_mean", self.current_mean, 2, minimum=-MAX_SPEED,
                     maximum=MAX_SPEED)
        check_choice(f"{name}.current_noise_axes", self.current_noise_axes, CURRENT_NOISE_AXES)
        if (self.estimate_current and self.current_noise_axes == "mean"
                and not np.hypot(*self.current_mean) > 1e-6):
            raise ValueError(
                f"{name}.current_noise_axes 'mean' takes the direction of current_mean, which "
                f"is zero: give current_mean, or use 'world', got {self.current_mean!r}")
        check_bool(f"{name}.estimate_disturbance", self.estimate_disturbance)
        check_vector(f"{name}.disturbance_noise_density", self.disturbance_noise_density, 3,
                     minimum=0.0, **noise)
        check_vector(f"{name}.disturbance_initial_std", self.disturbance_initial_std, 3,
                     minimum=0.0, **positive_noise)
        check_bool(f"{name}.estimate_thruster_loss", self.estimate_thruster_loss)
        check_number(f"{name}.thruster_loss_noise_density", self.thruster_loss_noise_density,
                     0.0, **noise)
        check_number(f"{name}.thruster_loss_initial_std", self.thruster_loss_initial_std, 0.0,
                     strict=True, floor=MIN_NOISE, ceiling=1.0)

    def state_size(self, num_thrusters: int | None = None) -> int:
        """6, plus 2 with ``estimate_current``, 3 with ``estimate_disturbance``, the vehicle's
        ``num_thrusters`` (None: the default vehicle's) with ``estimate_thruster_loss``."""
        return (6 + 2 * bool(self.estimate_current) + 3 * bool(self.estimate_disturbance)
                + default_num_thrusters(num_thrusters) * bool(self.estimate_thruster_loss))

    def initial_covariance(self, num_thrusters: int | None = None) -> np.ndarray:
        """P(0): ``initial_covariance_diagonal``, then the augmented states' variances."""
        diagonal = list(self.initial_covariance_diagonal)
        if self.estimate_current:
            diagonal += [float(self.current_initial_std) ** 2] * 2
        if self.estimate_disturbance:
            diagonal += list(np.square(np.asarray(self.disturbance_initial_std, float)))
        if self.estimate_thruster_loss:
            diagonal += ([float(self.thruster_loss_initial_std) ** 2]
                         * default_num_thrusters(num_thrusters))
        return np.diag(np.asarray(diagonal, float))

    def process_noise_density_matrix(self, num_thrusters: int | None = None) -> np.ndarray:
        """``Q_c = diag(pose_noise_density^2, acceleration_noise_density^2
        [, current_noise_density^2] [, disturbance_noise_density^2]
        [, thruster_loss_noise_density^2])``, n x n (n = ``state_size(num_thrusters)``); with
        ``current_noise_axes`` "mean" the current's 2 x 2 block is along^2 d d^T + across^2 e e^T
        (d the unit vector of current_mean, e across it)."""
        densities = [self.pose_noise_density, self.acceleration_noise_density]
        if self.estimate_current:
            densities.append(self.current_noise_density)
        if self.estimate_disturbance:
            densities.append(self.disturbance_noise_density)
        if self.estimate_thruster_loss:
            densities.append([self.thruster_loss_noise_density]
                             * default_num_thrusters(num_thrusters))
        density_matrix = np.diag(np.square(np.concatenate(densities).astype(float)))
        if self.estimate_current and self.current_noise_axes == "mean":
            # [along, across] the mean's direction d: Q_c = along^2 d d^T + across^2 e e^T.
            along, across = np.asarray(self.current_noise_density, float)
            d = np.asarray(self.current_mean, float) / np.hypot(*self.current_mean)
            e = np.array([-d[1], d[0]])
            density_matrix[6:8, 6:8] = along ** 2 * np.outer(d, d) + across ** 2 * np.outer(e, e)
        return density_matrix

    def history_seconds(self) -> float:
        """``history_length``, or DEFAULT_HISTORY_LENGTH for the default (null) with no latency
        known (see :meth:`for_latency`)."""
        return DEFAULT_HISTORY_LENGTH if self.history_length is None else self.history_length

    def for_latency(self, latency: float) -> "ExtendedKalmanFilterConfig":
        """This config with the default (null) ``history_length`` resolved for measurements up to
        ``latency`` s old on delivery: max(DEFAULT_HISTORY_LENGTH, latency + prediction_period
        + HISTORY_LATENCY_MARGIN). A given history_length is kept."""
        if self.history_length is not None:
            return self
        return dataclasses.replace(self, history_length=max(
            DEFAULT_HISTORY_LENGTH, latency + self.prediction_period + HISTORY_LATENCY_MARGIN))

    def history_capacity(self) -> int:
        """Number of history entries: every update over history_length, plus the current one."""
        return int(math.ceil(self.history_seconds() / self.prediction_period - 1e-9)) + 1


class ExtendedKalmanFilter(LeafSystem):
    """Extended Kalman filter on the nominal ODIN model, for the observer slot.

    Model (Eq. 1 with V_c = 0 and no fault; ``NominalOdinModel``), x = [eta; nu] = [x, y, psi,
    u, v, r] (with ``estimate_current`` also the world current [V_cx, V_cy] in the drag, with
    ``estimate_disturbance`` a body acceleration bias b on nu_dot, with ``estimate_thruster_loss``
    the thrusters' losses k (thrust B (I - K) T_cmd, Eq. 1-5), all random walks; n states):
        x_dot = f(x, T_cmd) + w,   w ~ white, density Q_c = diag(pose_noise_density^2,
                                                               acceleration_noise_density^2)
        position: z_p = [x, y] + v_p,  v_p ~ N(0, diag(position_noise_std^2))   H_p = [I2 0]
        heading:  z_h = psi + v_h,     v_h ~ N(0, heading_noise_std^2)          H_h = [0 0 1 0 0 0]
    (heading never wrapped, as the sensor delivers it). T_cmd is the thrust_command input: the
    filter is not told about faults (it may estimate them, ``estimate_thruster_loss``).

    Every ``prediction_period`` (offset 0) a discrete update at t_k:
      1. predicts (x, P) from t_(k-1) to t_k with the thrust command read now (the one held over
         [t_(k-1), t_k), since upstream updates at the same instant are not yet visible): RK4 mean,
         P <- Phi P Phi^T + Q_c dt (``predict``);
      2. stores the prior at t_k in the history (a window of ``history_length`` s);
      3. for each channel whose count input changed, logs the measurement (value, timestamp t_m;
         if several arrived since the last update, only the newest is seen) and re-filters from
         the newest history entry at or before the oldest new t_m through every logged
         measurement in time order (``auv_drake.model.ekf_history``): predict to t_m, correct
         (Joseph form), predict on through the stored thrusts to t_k. So a delayed measurement,
         even one older than another channel's already applied, gives the estimate the filter
         would have had with it at its timestamp. A measurement older than the history (or
         with a NaN timestamp) is dropped and counted.
    The first measurement of a channel initialises those pose components when
    ``initialize_from_first_measurement``; before any measurement the filter only predicts.

    Input ports:
      position_measurement (2): latest delivered [x, y], m, world frame.
      position_time (1): when it was taken, s.
      position_count (1): deliveries so far (a change means a new measurement).
      heading_measurement (1): latest delivered psi, rad.
      heading_time (1), heading_count (1): as for position.
      thrust_command (k): the commanded (saturated) thrust T1..Tk, N (k = B's columns).

    Output ports:
      pose_estimate (3): [x, y, psi] (m, m, rad, world), at the current time t.
      world_velocity_estimate (3): eta_dot = J(psi) nu (m/s, m/s, rad/s, world), at t.
        Both extrapolate the last posterior x_N (at t_N) by one Euler step of the nominal model,
        x_N + (t - t_N) f(x_N, T_cmd(t)); they read the state, the time and thrust_command only,
        and the pose not even thrust_command (its rows of the nominal model's f are the
        kinematics J(psi) nu).
      covariance_diagonal (6): diag P at the last update (m^2, m^2, rad^2, (m/s)^2, (m/s)^2,
        (rad/s)^2); from state.
      dropped_measurement_count (1): measurements dropped as older than the history; from state.
      model_force_estimate (3): every non-thrust body force of the model at the last posterior,
        hydro(nu, nu_r) + M b (N, N, N m); from state (``NominalOdinModel.model_force``).
      current_estimate (2, with estimate_current): [V_cx, V_cy], m/s, world; from state.
      disturbance_estimate (3, with estimate_disturbance): b, m/s^2, m/s^2, rad/s^2; from state.
      disturbance_force_estimate (3, with either): hydro(nu, nu_r) - hydro(nu, nu) + M b, the
        force the augmented states add to the nominal model (N, N, N m); from state. The loss
        states' force -B K T_cmd is not in it (it depends on the command it would correct).
      effectiveness_estimate (k, with estimate_thruster_loss): k_hat in [0, 1]; from state.

    Discrete state (all float, updated only by the periodic update):
      group 0, estimate (n + n^2; 42 for n = 6): posterior x and P (row-major) at the last update.
      group 1, bookkeeping (8): [t_N, position count seen, heading count seen, dropped count,
        position initialised, heading initialised, history size, log size].
      group 2, history (capacity x (1 + n + n^2 + k)): rows [t, prior x, prior P, thrust (k)],
        oldest first; capacity = ceil(history_length / prediction_period) + 1.
      group 3, measurement log (2 capacity x 5): rows [t_m, channel, z0, z1, initialises], in
        time order, pruned with the history.

    N vehicles (``batch_size``): N filters sharing the config and the sensors' timing, not the
    measurements (each vehicle's dropouts and outliers are its own; on an update only the
    vehicles with a new fix correct, each replaying from its own start row). Every port and state
    group above is the N vehicles' stacked (vehicle i's k-vector at [i k, (i + 1) k)), and an
    input ``active`` (N; 1 to run, 0 to hold the vehicle's state and outputs: no prediction, no
    correction, no extrapolation) is read by the update and the extrapolated outputs (a vehicle
    held, then run again, continues as a filter that skipped the held updates). The batch holds
    at most ``MAX_BATCH_HISTORY_FLOATS`` history floats (``max_batch_size`` vehicles). N = 1 has
    the ports above and no ``active``. Each update is one call of
    ``auv_drake.model.ekf_history.update_filters`` (compiled) on the four groups, the same code
    for one vehicle and N (vehicle i of N equals a one-vehicle filter fed its inputs:
    tests/test_batch_ekf.py).

    ``model`` (optional) replaces the nominal ODIN model with any object with ``derivatives(x, u)``
    and ``jacobian(x, u)`` over a 6-state and a k-input (the tests use a linear one), optionally
    ``predict`` and ``project``; the update then runs as Python (``python_update_filters``).
    Not scalar-convertible: an estimator of covariances in float; nothing differentiates it.
    """

    _ESTIMATE = 0
    _BOOKKEEPING = 1
    _HISTORY = 2
    _LOG = 3

    def __init__(self, vehicle: VehicleConfig | None = None,
                 params: ExtendedKalmanFilterConfig | None = None, model=None,
                 batch_size: int = 1):
        LeafSystem.__init__(self)
        self.batch_size = N = check_batch_size(batch_size)
        vehicle = VehicleConfig() if vehicle is None else vehicle
        params = ExtendedKalmanFilterConfig() if params is None else params
        check_config(params)
        self.params = dataclasses.replace(params, history_length=params.history_seconds())
        self.model = (NominalOdinModel(vehicle, params.estimate_current,
                                       params.estimate_disturbance,
                                       params.current_reversion_rate, params.current_mean,
                                       params.estimate_thruster_loss)
                      if model is None else model)
        self.num_thrusters = k = vehicle.num_thrusters()
        n = self._n = params.state_size(k)
        if getattr(self.model, "state_size", 6) != n:
            raise ValueError(f"ExtendedKalmanFilter: the model has {self.model.state_size} "
                             f"states, the parameters {n}")
        if hasattr(self.model, "load_kernels"):  # compiled code: loaded at the build
            self.model.load_kernels(stacked=N > 1)
        self._row_size = history_row_layout(n, k)[0]
        self._process_noise_density = params.process_noise_density_matrix(k)
        self._noise_covariances = {
            POSITION_CHANNEL: np.diag(np.square(np.array(params.position_noise_std, float))),
            HEADING_CHANNEL: np.array([[float(params.heading_noise_std) ** 2]]),
        }
        self._capacity = params.history_capacity()
        if N > max_batch_size(params, k):
            raise ValueError(
                f"ExtendedKalmanFilter: {N} vehicles' histories of {self._capacity} rows "
                f"(ekf.history_length {self.params.history_length:g} s / prediction_period "
                f"{params.prediction_period:g} s) of {self._row_size} floats are "
                f"{N * history_floats(params, k)} floats, more than {MAX_BATCH_HISTORY_FLOATS} "
                f"(at most {max_batch_size(params, k)} vehicles): use a smaller batch or a shorter "
                "history_length")

        for name, size in MEASUREMENT_INPUTS.items():
            setattr(self, f"{name}_input_port", self.DeclareVectorInputPort(name, size * N))
        self.thrust_command_input_port = self.DeclareVectorInputPort("thrust_command", k * N)
        self.active_input_port = (None if N == 1 else
                                  self.DeclareVectorInputPort("active", N))

        initial_P = params.initial_covariance(k)
        initial_x = np.concatenate([np.array(params.initial_estimate, float), np.zeros(n - 6)])
        self.DeclareDiscreteState(BasicVector(np.tile(
            np.concatenate([initial_x, initial_P.reshape(-1)]), N)))
        self.DeclareDiscreteState(BOOKKEEPING_SIZE * N)
        self.DeclareDiscreteState(N * self._capacity * self._row_size)
        self.DeclareDiscreteState(N * 2 * self._capacity * LOG_ROW_SIZE)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=params.prediction_period, offset_sec=0.0, update=self._update)
        # The update is one call of ekf_history.update_filters: compiled with the nominal
        # model's constants, or the same functions as Python with a model of the caller's.
        # (Imported here, not at the top: a run without the filter does not load the compiler.)
        from auv_drake.model import ekf_history
        if hasattr(self.model, "kernel_constants"):
            self._update_filters = ekf_history.update_filters
            self._kernel_model = self.model.kernel_constants()
        else:
            self._update_filters = ekf_history.python_update_filters(self.model)
            self._kernel_model = self.model
        self._settings = np.zeros(3)
        self._settings[ekf_history.HISTORY_LENGTH] = self.params.history_length
        self._settings[ekf_history.PREDICTION_PERIOD] = params.prediction_period
        self._settings[ekf_history.INITIALIZE] = float(
            bool(params.initialize_from_first_measurement))
        self._group_widths = ((self._ESTIMATE, n + n * n), (self._BOOKKEEPING, BOOKKEEPING_SIZE),
                              (self._HISTORY, self._capacity * self._row_size),
                              (self._LOG, 2 * self._capacity * LOG_ROW_SIZE))
        self._update_inputs = [self.thrust_command_input_port] + [
            getattr(self, f"{name}_input_port") for name in (
                "position_count", "heading_count", "position_time", "heading_time",
                "position_measurement", "heading_measurement")]
        self._one_vehicle = np.zeros(1, dtype=np.int64)
        self._load_update()

        extrapolation = {self.xd_ticket(), self.time_ticket(),
                         self.thrust_command_input_port.ticket()}
        if N > 1:
            extrapolation.add(self.active_input_port.ticket())
        # A model whose pose rows of f read no thrust (NominalOdinModel.extrapolated_pose: the
        # kinematics) extrapolates the pose from the state and the time alone: the continuous
        # blocks reading it at every integrator stage do not re-evaluate the thrust's path.
        self._extrapolated_pose = getattr(self.model, "extrapolated_pose", None)
        self._pose_estimate_of = (getattr(self.model, "pose_estimate_of", None)
                                  if N == 1 and self._extrapolated_pose is not None else None)
        self._world_velocity_estimate_of = (
            getattr(self.model, "world_velocity_estimate_of", None) if N == 1 else None)
        pose_extrapolation = extrapolation if self._extrapolated_pose is None else (
            extrapolation - {self.thrust_command_input_port.ticket()})
        from_state = {self.xd_ticket()}
        # The augmented states' estimates are at the last update (from state: no feedthrough,
        # so the force may be fed forward into the allocation without an algebraic loop); the
        # loss states' port has ThrusterEffectivenessEstimator's name, for the same consumers.
        self._loss = slice(n - k, n) if params.estimate_thruster_loss else None
        start = n - 3 - (0 if self._loss is None else k)
        self._disturbance = slice(start, start + 3)
        outputs = [
            ("pose_estimate", 3, self._calc_pose_estimate, pose_extrapolation, True),
            ("world_velocity_estimate", 3, self._calc_world_velocity_estimate, extrapolation,
             True),
            ("covariance_diagonal", 6, self._calc_covariance_diagonal, from_state, True),
            ("dropped_measurement_count", 1, self._calc_dropped_measurement_count, from_state,
             True),
            ("current_estimate", 2, self._calc_current_estimate, from_state,
             params.estimate_current),
            ("disturbance_estimate", 3, self._calc_disturbance_estimate, from_state,
             params.estimate_disturbance),
            ("model_force_estimate", 3, self._calc_model_force_estimate, from_state,
             hasattr(self.model, "model_force")),
            ("disturbance_force_estimate", 3, self._calc_disturbance_force_estimate,
             from_state, params.estimate_current or params.estimate_disturbance),
            ("effectiveness_estimate", k, self._calc_effectiveness_estimate,
             from_state, params.estimate_thruster_loss)]
        for name, size, calc, prerequisites, declared in outputs:
            setattr(self, f"{name}_output_port", self.DeclareVectorOutputPort(
                name, size * N, calc, prerequisites_of_calc=prerequisites) if declared else None)

    # -- state access -------------------------------------------------------
    def _group(self, context, group) -> np.ndarray:
        """Discrete state group ``group``: (k,) for one vehicle, (N, k) for N; read-only views."""
        value = context.get_discrete_state().value(group)
        return value if self.batch_size == 1 else batch_rows(value, self.batch_size)

    def estimate(self, context):
        """(x, P) of the last update, copies: (n,), (n, n) for one vehicle; (N, n), (N, n, n)
        for N."""
        value = self._group(context, self._ESTIMATE)
        n = self._n
        return np.array(value[..., :n]), np.array(value[..., n:]).reshape(
            value.shape[:-1] + (n, n))

    # -- the update -----------------------------------------------------------
    def _load_update(self):
        """Load (the first time on a machine: compile) the update's kernel for the arrays the
        update passes (the old groups read-only, as the context gives them), on no vehicle, so
        that the build pays for it rather than the first update."""
        N = self.batch_size
        stored = [np.zeros((N, width)) for _, width in self._group_widths]
        for group in stored:
            group.setflags(write=False)
        self._call_update(np.zeros(0, dtype=np.int64), 0.0, stored,
                          [np.zeros((N, width)) for _, width in self._group_widths],
                          [np.zeros((N, port.size() // N)) for port in self._update_inputs])

    def _call_update(self, vehicles, t, stored, written, inputs):
        """``update_filters`` at t for ``vehicles`` on the groups as they were (``stored``) and
        as they become (``written``), each (N, width) in ``_group_widths``' order, and the
        ``_update_inputs`` (each (N, size)); returns its (vehicle, outcome)."""
        N, capacity, row_size = self.batch_size, self._capacity, self._row_size
        return self._update_filters(
            vehicles, t,
            stored[2].reshape(N, capacity, row_size), written[2].reshape(N, capacity, row_size),
            stored[0], written[0], stored[1], written[1],
            stored[3].reshape(N, 2 * capacity, LOG_ROW_SIZE),
            written[3].reshape(N, 2 * capacity, LOG_ROW_SIZE), *inputs, self._settings,
            self._process_noise_density, self._noise_covariances[POSITION_CHANNEL],
            self._noise_covariances[HEADING_CHANNEL], self._kernel_model)

    def _update(self, context, discrete_state):
        """One call of ``update_filters`` on the groups as they were (the context's) and as they
        become (``discrete_state``'s, which Drake pre-sets to the old values: a frozen vehicle's
        rows are left so)."""
        N = self.batch_size
        if N == 1:
            vehicles = self._one_vehicle
        else:
            vehicles = np.flatnonzero(self.active_input_port.Eval(context) > 0.5)
            if len(vehicles) == 0:
                return EventStatus.Succeeded()  # every vehicle holds (the state is pre-copied)
        values = context.get_discrete_state()
        stored, written = [], []
        for group, width in self._group_widths:
            stored.append(values.value(group).reshape(N, width))
            written.append(discrete_state.get_mutable_value(group).reshape(N, width))
        t = context.get_time()
        vehicle, outcome = self._call_update(
            vehicles, t, stored, written,
            [port.Eval(context).reshape(N, -1) for port in self._update_inputs])
        if vehicle >= 0:
            raise RuntimeError(self._update_error(t, vehicle, outcome, stored[1][vehicle],
                                                  stored[3][vehicle]))
        return EventStatus.Succeeded()

    def _update_error(self, t, vehicle, outcome, bookkeeping, log) -> str:
        """The message of an update ``update_filters`` refused for ``vehicle`` (``outcome``;
        its stored bookkeeping and log groups)."""
        from auv_drake.model.ekf_history import LOG_FULL
        which = f" (vehicle {vehicle})" if self.batch_size > 1 else ""
        if outcome == LOG_FULL:
            return (f"ExtendedKalmanFilter: measurement log overflow at t = {t}{which} "
                    f"(capacity {2 * self._capacity}: two fixes an update over the history; "
                    "the updates' times must increase)")
        history_size, log_size = bookkeeping[HISTORY_SIZE], bookkeeping[LOG_SIZE]
        if 0 <= history_size <= self._capacity and 0 <= log_size <= 2 * self._capacity:
            channels = np.unique(log.reshape(-1, LOG_ROW_SIZE)[:int(log_size), 1])
            return (f"ExtendedKalmanFilter: discrete state at t = {t}{which} has log rows of "
                    f"channels {channels.tolist()}, expected {POSITION_CHANNEL} (position) and "
                    f"{HEADING_CHANNEL} (heading)")
        return (f"ExtendedKalmanFilter: discrete state at t = {t}{which} has history size "
                f"{history_size:g} and log size {log_size:g}, expected at most {self._capacity} "
                f"and {2 * self._capacity}")

    # -- outputs --------------------------------------------------------------
    def _extrapolation_time(self, context):
        """t - t_N, the time since the last update: a float for one vehicle (0 before the
        first update), (N,) for N (0 for a frozen vehicle)."""
        bookkeeping = self._group(context, self._BOOKKEEPING)
        if self.batch_size == 1:
            return (context.get_time() - bookkeeping[T_LAST] if bookkeeping[HISTORY_SIZE] > 0
                    else 0.0)
        moving = (self.active_input_port.Eval(context) > 0.5) & (
            bookkeeping[:, HISTORY_SIZE] > 0)
        return np.where(moving, context.get_time() - bookkeeping[:, T_LAST], 0.0)

    def extrapolated_state(self, context) -> np.ndarray:
        """x_N + (t - t_N) f(x_N, T_cmd(t)): the estimate at the context's time, (n,) for one
        vehicle; (N, n) for N (a frozen vehicle's x_N)."""
        x = np.array(self._group(context, self._ESTIMATE)[..., :self._n])
        thrust = self.thrust_command_input_port.Eval(context)
        if self.batch_size > 1:
            thrust = batch_rows(thrust, self.batch_size)
        return extrapolate(self.model, x, self._extrapolation_time(context), thrust)

    def _state_estimate(self, context):
        """x of the last update, (n,) or (N, n), a read-only view."""
        return self._group(context, self._ESTIMATE)[..., :self._n]

    def _compiled_estimate(self, kernel, context, *inputs):
        """One vehicle's estimate at the context's time by the model's compiled ``kernel``, one
        call on the discrete state's own arrays (at every integrator stage of its readers)."""
        values = context.get_discrete_state()
        return kernel(values.value(self._ESTIMATE), values.value(self._BOOKKEEPING),
                      context.get_time(), T_LAST, HISTORY_SIZE, *inputs)

    def _calc_pose_estimate(self, context, output):
        if self._pose_estimate_of is not None:
            output.SetFromVector(self._compiled_estimate(self._pose_estimate_of, context))
        elif self._extrapolated_pose is None:
            output.SetFromVector(self.extrapolated_state(context)[..., :3].reshape(-1))
        else:
            output.SetFromVector(self._extrapolated_pose(
                self._state_estimate(context), self._extrapolation_time(context)).reshape(-1))

    def _calc_world_velocity_estimate(self, context, output):
        if self._world_velocity_estimate_of is not None:
            output.SetFromVector(self._compiled_estimate(
                self._world_velocity_estimate_of, context,
                self.thrust_command_input_port.Eval(context)))
        else:
            output.SetFromVector(world_velocity(self.extrapolated_state(context)).reshape(-1))

    def _calc_covariance_diagonal(self, context, output):
        value, n = self._group(context, self._ESTIMATE), self._n
        P = value[..., n:].reshape(value.shape[:-1] + (n, n))
        output.SetFromVector(np.diagonal(P, axis1=-2, axis2=-1)[..., :6].reshape(-1))

    def _calc_current_estimate(self, context, output):
        output.SetFromVector(self._state_estimate(context)[..., 6:8].reshape(-1))

    def _calc_disturbance_estimate(self, context, output):
        output.SetFromVector(self._state_estimate(context)[..., self._disturbance].reshape(-1))

    def _calc_effectiveness_estimate(self, context, output):
        output.SetFromVector(self._state_estimate(context)[..., self._loss].reshape(-1))

    def _calc_model_force_estimate(self, context, output):
        output.SetFromVector(self.model.model_force(self._state_estimate(context)).reshape(-1))

    def _calc_disturbance_force_estimate(self, context, output):
        output.SetFromVector(
            self.model.disturbance_force(self._state_estimate(context)).reshape(-1))

    def _calc_dropped_measurement_count(self, context, output):
        output.SetFromVector(np.reshape(
            self._group(context, self._BOOKKEEPING)[..., DROPPED], -1))

    # -- port getters ---------------------------------------------------------
    def get_thrust_command_input_port(self):
        return self.thrust_command_input_port

    def get_pose_estimate_output_port(self):
        return self.pose_estimate_output_port

    def get_world_velocity_estimate_output_port(self):
        return self.world_velocity_estimate_output_port

    def get_covariance_diagonal_output_port(self):
        return self.covariance_diagonal_output_port

