"""An extended Kalman filter with the nominal ODIN model (issue 12, item 4) as a Drake system.

The estimator a practitioner would try first: the vehicle model of Eq. 1 with no current and no
fault, driven by the commanded thrust, corrected by the position and heading channels of
``SENSOR_INTERFACE`` (each with its own clock and latency). It sits in the observer slot beside the
paper's sliding-mode observer and reads the same measurements, but not the network's F_hat: the
unmodelled current drag and the fault are left to the process noise (see
``ExtendedKalmanFilterConfig.acceleration_noise_density``), unless augmented states estimate them
(``estimate_current``, ``estimate_disturbance``, ``estimate_thruster_loss``).

The filter's arithmetic lives in pure functions (:func:`predict`, :func:`update`,
:func:`reset_components`) and a small replay routine (:func:`refilter`) that the LeafSystem calls
on its discrete state; a test can drive the very same code with a linear model
(:class:`ExtendedKalmanFilter` takes an optional ``model``).

The model interface (``model.derivatives(x, thrust) -> (6,)``, ``model.jacobian(x, thrust) ->
(6, 6)``) is met by :class:`NominalOdinModel`, which reuses the plant's own equations
(``auv_drake.blocks.plant``) with a zero current.
"""

# No `from __future__ import annotations`: yaml_load_typed needs real type hints on the configs.
import dataclasses
import math
from typing import List

import numpy as np
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from auv_drake.blocks.pose_sensor import (
    declare_estimate_output_ports,
    declare_measurement_input_ports,
)
from auv_drake.model.validation import (
    MAX_FREQUENCY,
    MAX_NOISE,
    MAX_PERIOD,
    MAX_SPEED,
    MAX_TIME,
    MIN_NOISE,
    MIN_PERIOD,
    check_bool,
    check_choice,
    check_history_rows,
    check_number,
    check_vector,
)
from auv_drake.model.vehicle import VehicleConfig, mass_matrix

#: The axes ExtendedKalmanFilterConfig.current_noise_density may be given in.
CURRENT_NOISE_AXES = ("world", "mean")

#: Thrusters of the vehicle (the loss states' count).
NUM_THRUSTERS = 4
#: Cap on each loss estimate's variance (standard deviation 1: the whole of [0, 1]).
MAX_LOSS_VARIANCE = 1.0

#: Channel numbers of the measurement log.
POSITION_CHANNEL = 0
HEADING_CHANNEL = 1

#: H of each channel (Eq. of the measurement models z = H x + noise).
POSITION_MEASUREMENT_MATRIX = np.array([[1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                                        [0.0, 1.0, 0.0, 0.0, 0.0, 0.0]])
HEADING_MEASUREMENT_MATRIX = np.array([[0.0, 0.0, 1.0, 0.0, 0.0, 0.0]])


# -- broadcasting over a leading axis of vehicles --------------------------------------------
# The filter's math takes one vehicle (x (n,), P (n, n), thrust (4,)) or a stack (x (N, n),
# P (N, n, n), thrust (N, 4); auv_drake.blocks.batch.ekf). These helpers keep a one-vehicle call
# on exactly the operations it ran before (math.cos, M @ v, A.T) and give a stack the same
# per-row arithmetic (np.cos, stacked matmul: the tests check row i against the single call).

def _cos_sin(angle):
    """(cos, sin) of a scalar (math) or of an array (numpy)."""
    if isinstance(angle, np.ndarray):
        return np.cos(angle), np.sin(angle)
    return math.cos(angle), math.sin(angle)


def _components(array):
    """A stack (N, n) or (N, n, n) indexed by its components first: a view (n, N) or (n, n, N),
    so that ``view[i]`` / ``view[i, j]`` read and write component i (or (i, j)) of every vehicle
    as the single call's ``array[i]`` does (the callers use ``array`` itself for one vehicle)."""
    return np.moveaxis(array, 0, -1)


def _matvec(matrix, vector):
    """matrix @ vector for one vector (k,); for a stack of vectors (N, k) each row's product
    (``matrix`` (m, k) shared or (N, m, k) per row)."""
    if vector.ndim == 1:
        return matrix @ vector
    return (matrix @ vector[..., None])[..., 0]


def _transpose(matrix):
    """matrix.T, or each matrix's transpose for a stack (N, m, k)."""
    return matrix.T if matrix.ndim == 2 else np.swapaxes(matrix, -1, -2)


def _stack(*components):
    """The vector of ``components`` (scalars: (k,); arrays (N,): (N, k))."""
    for component in components:
        if isinstance(component, np.ndarray):
            return np.stack(np.broadcast_arrays(*components), axis=-1)
    return np.array(components)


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
    # Default: the "real sensor" trial (5 mm); set it to the sensor's figure.
    position_noise_std: List[float] = dataclasses.field(default_factory=lambda: [0.005, 0.005])
    # Standard deviation of the heading measurement noise the filter assumes, rad (> 0). Default:
    # 2 mrad, a fibre-optic gyro compass (shared/design/sensors.md).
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
    # consumer sees a measurement one update after its delivery. 0.5 s covers the acoustic
    # preset's 0.1 s latency plus a 0.1 s sample period with margin.
    history_length: float = 0.5
    # Augmented states (default off: the 6-state filter above). True: two more states, the world
    # current [V_cx, V_cy] (m/s), entering the model's drag through nu_r = nu - J(psi)^T V_c as in
    # the plant (Eq. 1), a random walk of density ``current_noise_density``. With it the
    # prediction between fixes carries the current's drag instead of leaving it to the
    # acceleration noise (the filter's lag under current: the issue-12 presets' bias).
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
    # True: four more states, each thruster's loss of effectiveness k_i (the paper's fault model
    # tau = B (I - K) u, Eq. 1-5: k_i = 0 healthy, 1 dead), a random walk of density
    # ``thruster_loss_noise_density``, so the prediction is driven by B (I - K_hat) T_cmd instead
    # of the commanded thrust: the filter learns the fault, which the bias states only follow
    # (their force does not scale with the command). The estimate is projected onto [0, 1] (and
    # its variance capped at 1) after every prediction and correction, the stored history
    # included (NominalOdinModel.project), and published on ``effectiveness_estimate``.
    estimate_thruster_loss: bool = False
    # Spectral density (square root) of each loss's random walk, 1/sqrt(s) (>= 0). Default: the
    # paper's ramp to 0.5 with a 4 s time constant (Eq. 41), 0.12/s at its steepest: a standard
    # deviation of 0.2 grows in 4 s.
    thruster_loss_noise_density: float = 0.1
    # Standard deviation of the initial loss estimate (0), (> 0): small, a healthy vehicle.
    thruster_loss_initial_std: float = 0.02

    def validate(self):
        """Raises ValueError naming the field if a value is out of range."""
        name = "ExtendedKalmanFilterConfig"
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
        check_number(f"{name}.history_length", self.history_length, 0.0, ceiling=MAX_TIME)
        if not self.history_length >= self.prediction_period:
            raise ValueError(
                f"{name}.history_length must be >= prediction_period ({self.prediction_period} s): "
                f"a measurement is seen one update after its delivery, got {self.history_length}")
        check_history_rows(name, self.history_length, self.prediction_period,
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

    def state_size(self) -> int:
        """6, plus 2 with ``estimate_current``, 3 with ``estimate_disturbance``, 4 with
        ``estimate_thruster_loss``."""
        return (6 + 2 * bool(self.estimate_current) + 3 * bool(self.estimate_disturbance)
                + NUM_THRUSTERS * bool(self.estimate_thruster_loss))

    def initial_covariance(self) -> np.ndarray:
        """P(0): ``initial_covariance_diagonal``, then the augmented states' variances."""
        diagonal = list(self.initial_covariance_diagonal)
        if self.estimate_current:
            diagonal += [float(self.current_initial_std) ** 2] * 2
        if self.estimate_disturbance:
            diagonal += list(np.square(np.asarray(self.disturbance_initial_std, float)))
        if self.estimate_thruster_loss:
            diagonal += [float(self.thruster_loss_initial_std) ** 2] * NUM_THRUSTERS
        return np.diag(np.asarray(diagonal, float))

    def process_noise_density_matrix(self) -> np.ndarray:
        """Q_c = diag(pose_noise_density^2, acceleration_noise_density^2[, current_noise_
        density^2][, disturbance_noise_density^2][, thruster_loss_noise_density^2]), n x n
        (n = ``state_size()``); with ``current_noise_axes`` "mean" the current's 2 x 2 block is
        along^2 d d^T + across^2 e e^T (d the unit vector of current_mean, e across it)."""
        densities = [self.pose_noise_density, self.acceleration_noise_density]
        if self.estimate_current:
            densities.append(self.current_noise_density)
        if self.estimate_disturbance:
            densities.append(self.disturbance_noise_density)
        if self.estimate_thruster_loss:
            densities.append([self.thruster_loss_noise_density] * NUM_THRUSTERS)
        density_matrix = np.diag(np.square(np.concatenate(densities).astype(float)))
        if self.estimate_current and self.current_noise_axes == "mean":
            # [along, across] the mean's direction d: Q_c = along^2 d d^T + across^2 e e^T.
            along, across = np.asarray(self.current_noise_density, float)
            d = np.asarray(self.current_mean, float) / np.hypot(*self.current_mean)
            e = np.array([-d[1], d[0]])
            density_matrix[6:8, 6:8] = along ** 2 * np.outer(d, d) + across ** 2 * np.outer(e, e)
        return density_matrix

    def history_capacity(self) -> int:
        """Number of history entries: every update over history_length, plus the current one."""
        return int(math.ceil(self.history_length / self.prediction_period - 1e-9)) + 1


class NominalOdinModel:
    """The nominal ODIN model of the filter: Eq. 1 driven by the commanded thrust (with the
    estimated current and losses when the filter has those states).

    f(x, thrust) = [J(psi) nu; M^-1 (B (I - K) thrust - C_RB(nu) nu - C_A(nu_r) nu_r - D(nu_r)
    nu_r) (+ b)], x = [eta; nu (; V_cx, V_cy) (; b) (; k)], nu_r = nu - J(psi)^T V_c (nu without
    the current state), K = diag(k) (0 without the loss states). The hydrodynamic force and the
    Jacobian F = df/dx are written out in closed form for ODIN's structure (diagonal added mass
    and drag, ``auv_drake.model.vehicle``'s parameters) in floats: one filter step calls f four
    times and F once, and the generic matrix helpers cost most of a step in Python. The tests
    check f against ``plant_state_derivatives`` and F against AutoDiffXd through it, with and
    without a current and losses.
    """

    def __init__(self, vehicle: VehicleConfig, estimate_current: bool = False,
                 estimate_disturbance: bool = False, current_reversion_rate: float = 0.0,
                 current_mean=(0.0, 0.0), estimate_thruster_loss: bool = False):
        vehicle.validate()
        self._vehicle = vehicle
        # Constant parts of Eq. 1, computed once (the filter calls f ~10 times a step).
        self._thruster_matrix = vehicle.thruster_matrix_array()
        self._mass_matrix = mass_matrix(vehicle)
        self._mass_matrix_inverse = np.linalg.inv(self._mass_matrix)
        # Augmented states (ExtendedKalmanFilterConfig.estimate_current / estimate_disturbance):
        # x = [eta, nu, (V_cx, V_cy), (b_u, b_v, b_r), (k_1..k_4)].
        self.estimate_current = bool(estimate_current)
        self.estimate_disturbance = bool(estimate_disturbance)
        self.estimate_thruster_loss = bool(estimate_thruster_loss)
        self._current = slice(6, 8) if self.estimate_current else None
        start = 6 + 2 * self.estimate_current
        self._disturbance = slice(start, start + 3) if self.estimate_disturbance else None
        start += 3 * self.estimate_disturbance
        self.loss = (slice(start, start + NUM_THRUSTERS) if self.estimate_thruster_loss
                     else None)
        self.state_size = start + NUM_THRUSTERS * self.estimate_thruster_loss
        # The current state's mean reversion (ExtendedKalmanFilterConfig.current_reversion_rate).
        self._current_reversion_rate = check_number("current_reversion_rate",
                                                    current_reversion_rate, 0.0,
                                                    ceiling=MAX_FREQUENCY)
        self._current_mean = np.array(check_vector("current_mean", current_mean, 2,
                                                   minimum=-MAX_SPEED, maximum=MAX_SPEED),
                                      dtype=float)

    def _relative_velocity_terms(self, state):
        """(c, s, u_r, v_r, current offset terms) of nu_r = nu - J(psi)^T [V_cx, V_cy, 0]."""
        x = state if state.ndim == 1 else _components(state)
        c, s = _cos_sin(x[2])
        u, v = x[3], x[4]
        if self._current is None:
            return c, s, u, v, 0.0, 0.0
        current_x, current_y = x[6], x[7]
        along = c * current_x + s * current_y     # J^T V_c, body x
        across = -s * current_x + c * current_y   # J^T V_c, body y
        return c, s, u - along, v - across, along, across

    def relative_velocity(self, state) -> np.ndarray:
        """nu_r = nu - J(psi)^T [V_cx, V_cy, 0] (nu without a current state)."""
        _, _, u_r, v_r, _, _ = self._relative_velocity_terms(state)
        return _stack(u_r, v_r, state[..., 5])

    def _hydrodynamic_force(self, u, v, r, u_r, v_r):
        """-C_RB(nu) nu - C_A(nu_r) nu_r - D(nu_r) nu_r of ``vehicle.hydrodynamic_force``,
        written out for ODIN's diagonal added mass and drag (r_r = r: the current does not
        rotate), in floats. The tests check it against the vehicle's function."""
        vehicle = self._vehicle
        m, Xa, Ya = vehicle.mass, vehicle.added_mass_surge, vehicle.added_mass_sway
        return (m * v * r + Ya * v_r * r
                - (vehicle.linear_drag_surge + vehicle.quadratic_drag_surge * abs(u_r)) * u_r,
                -m * u * r - Xa * u_r * r
                - (vehicle.linear_drag_sway + vehicle.quadratic_drag_sway * abs(v_r)) * v_r,
                (Xa - Ya) * u_r * v_r
                - (vehicle.linear_drag_yaw + vehicle.quadratic_drag_yaw * abs(r)) * r)

    def project(self, x, P):
        """(x, P) with each loss estimate projected onto [0, 1] and its variance capped at
        ``MAX_LOSS_VARIANCE`` (an unexcited thruster's random walk would otherwise grow far past
        the range; the row and column are scaled, which keeps P positive semi-definite);
        unchanged without the loss states. Called after every prediction and correction."""
        if self.loss is None:
            return x, P
        x = x.copy()
        x[..., self.loss] = np.clip(x[..., self.loss], 0.0, 1.0)
        variance = np.diagonal(P, axis1=-2, axis2=-1)[..., self.loss]
        if np.any(variance > MAX_LOSS_VARIANCE):
            # (A stack: rows without an excess variance are scaled by exactly 1.)
            scale = np.ones(x.shape)
            scale[..., self.loss] = np.sqrt(np.minimum(1.0, MAX_LOSS_VARIANCE / variance))
            P = P * (np.outer(scale, scale) if scale.ndim == 1
                     else scale[..., :, None] * scale[..., None, :])
        return x, P

    def delivered_thrust(self, state, thrust) -> np.ndarray:
        """(I - K) thrust, N: the thrust with the estimated losses (``thrust`` without them)."""
        if self.loss is None:
            return thrust
        return (1.0 - state[..., self.loss]) * thrust

    def derivatives(self, state, thrust) -> np.ndarray:
        """x_dot = f(x, thrust), shape (n,): ``plant_state_derivatives`` with the estimated
        current (zero without the current state) and the estimated losses, plus the bias on
        nu_dot; the augmented states' derivatives are 0 (random walks), the current's -mu (V_c -
        mean) with a reversion rate. Closed form (``_hydrodynamic_force``), constant matrices
        computed once."""
        single = state.ndim == 1
        c, s, u_r, v_r, _, _ = self._relative_velocity_terms(state)
        x = state if single else _components(state)
        u, v, r = x[3], x[4], x[5]
        derivative = np.zeros(state.shape[:-1] + (self.state_size,))
        d = derivative if single else _components(derivative)
        d[0] = c * u - s * v
        d[1] = s * u + c * v
        d[2] = r
        hydrodynamic_force = self._hydrodynamic_force(u, v, r, u_r, v_r)
        if not single:  # a stack: the three (N,) components as (N, 3)
            hydrodynamic_force = _stack(*hydrodynamic_force)
        derivative[..., 3:6] = _matvec(self._mass_matrix_inverse, (
            _matvec(self._thruster_matrix, self.delivered_thrust(state, thrust))
            + hydrodynamic_force))
        if self._disturbance is not None:
            derivative[..., 3:6] += state[..., self._disturbance]
        if self._current is not None and self._current_reversion_rate:
            derivative[..., self._current] = -self._current_reversion_rate * (
                state[..., self._current] - self._current_mean)
        return derivative

    def model_force(self, state) -> np.ndarray:
        """Every non-thrust body force (N, N, N m) of the model at ``state``:
        hydro(nu, nu_r) + M b (M nu_dot = B (I - K) thrust + this)."""
        _, _, u_r, v_r, _, _ = self._relative_velocity_terms(state)
        x = state if state.ndim == 1 else _components(state)
        force = _stack(*self._hydrodynamic_force(x[3], x[4], x[5], u_r, v_r))
        if self._disturbance is not None:
            force = force + _matvec(self._mass_matrix, state[..., self._disturbance])
        return force

    def disturbance_force(self, state) -> np.ndarray:
        """The body force (N, N, N m) the augmented states add to the nominal model at ``state``:
        hydro(nu, nu_r) - hydro(nu, nu) + M b (zeros for the 6-state model)."""
        x = state if state.ndim == 1 else _components(state)
        u, v, r = x[3], x[4], x[5]
        force = np.zeros(state.shape[:-1] + (3,))
        if self._current is not None:
            _, _, u_r, v_r, _, _ = self._relative_velocity_terms(state)
            force += (_stack(*self._hydrodynamic_force(u, v, r, u_r, v_r))
                      - _stack(*self._hydrodynamic_force(u, v, r, u, v)))
        if self._disturbance is not None:
            force += _matvec(self._mass_matrix, state[..., self._disturbance])
        return force

    def jacobian(self, state, thrust) -> np.ndarray:
        """F = df/dx at (state, thrust), n x n, analytic (the thrust enters linearly, so F
        depends on it only through the loss columns, -M^-1 B diag(thrust)). With no current f
        does not depend on the position (Eq. 1 reads it nowhere): those columns are zero; with
        the current state they stay zero (the current is uniform). The quadratic drag's
        d(|a| a)/da = 2 |a|.
        """
        vehicle = self._vehicle
        m, Xa, Ya = vehicle.mass, vehicle.added_mass_surge, vehicle.added_mass_sway
        c, s, u_r, v_r, along, across = self._relative_velocity_terms(state)
        n = self.state_size
        single = state.ndim == 1
        x = state if single else _components(state)
        u, v, r = x[3], x[4], x[5]
        vector = np.array if single else (lambda components: _stack(*components))
        jacobian = np.zeros(state.shape[:-1] + (n, n))
        J = jacobian if single else _components(jacobian)
        # Kinematics eta_dot = J(psi) nu.
        J[0, 2] = -s * u - c * v
        J[1, 2] = c * u - s * v
        J[0, 3], J[0, 4] = c, -s
        J[1, 3], J[1, 4] = s, c
        J[2, 5] = 1.0
        # d hydro / d (u_r, v_r, r) at fixed (u, v), and the explicit d/du, d/dv (C_RB).
        d_u_r = vector([-(vehicle.linear_drag_surge
                          + 2.0 * vehicle.quadratic_drag_surge * abs(u_r)),
                        -Xa * r, (Xa - Ya) * v_r])
        d_v_r = vector([Ya * r, -(vehicle.linear_drag_sway
                                  + 2.0 * vehicle.quadratic_drag_sway * abs(v_r)),
                        (Xa - Ya) * u_r])
        d_r = vector([m * v + Ya * v_r, -m * u - Xa * u_r,
                      -(vehicle.linear_drag_yaw + 2.0 * vehicle.quadratic_drag_yaw * abs(r))])
        hydro = np.zeros(state.shape[:-1] + (3, n))
        hydro[..., :, 3] = d_u_r + vector([0.0, -m * r, 0.0])  # du_r/du = 1
        hydro[..., :, 4] = d_v_r + vector([m * r, 0.0, 0.0])   # dv_r/dv = 1
        hydro[..., :, 5] = d_r
        if self._current is not None:
            # u_r = u - (c V_x + s V_y), v_r = v - (-s V_x + c V_y).
            if not single:  # per-vehicle factors of the (N, 3) columns
                c, s, along, across = (value[:, None] for value in (c, s, along, across))
            hydro[..., :, 2] = -d_u_r * across + d_v_r * along  # du_r/dpsi, dv_r/dpsi
            hydro[..., :, 6] = -c * d_u_r + s * d_v_r
            hydro[..., :, 7] = -s * d_u_r - c * d_v_r
        jacobian[..., 3:6, :] = self._mass_matrix_inverse @ hydro
        if self._disturbance is not None:
            start = self._disturbance.start
            jacobian[..., 3:6, start:start + 3] += np.eye(3)
        if self._current is not None and self._current_reversion_rate:
            J[6, 6] = J[7, 7] = -self._current_reversion_rate
        if self.loss is not None:
            thrust = np.asarray(thrust, dtype=float)
            jacobian[..., 3:6, self.loss] = -self._mass_matrix_inverse @ (
                self._thruster_matrix * (thrust if single else thrust[:, None, :]))
        return jacobian


def predict(model, x, P, thrust, dt, process_noise_density):
    """Propagate (x, P) over dt with the thrust held; returns new (x, P).

    Mean: one classical RK4 step of x_dot = f(x, thrust). Covariance: P <- Phi P Phi^T + Q_c dt,
    Phi = I + A + A^2/2 + A^3/6 + A^4/24 with A = F dt, F = df/dx at the start of the interval: the
    transition matrix of that RK4 step for the linearised model (for a linear model it is exactly
    the RK4 step's matrix, so mean and covariance see the same discretisation). P is symmetrised.
    dt <= 0 returns the inputs unchanged.

    Broadcasts over a leading axis of vehicles (x (N, n), P (N, n, n), thrust (N, 4)) with dt a
    scalar or one per vehicle (N,): a vehicle whose dt <= 0 keeps its rows unchanged.
    """
    if np.ndim(dt) == 0:
        if not dt > 0:
            return x, P
        dt_x = dt_P = dt
    else:
        dt = np.asarray(dt, dtype=float)
        moved = dt > 0
        if not moved.all():  # predict the moving rows only
            x, P = x.copy(), P.copy()
            if moved.any():
                x[moved], P[moved] = predict(model, x[moved], P[moved],
                                             np.asarray(thrust)[moved], dt[moved],
                                             process_noise_density)
            return x, P
        dt_x, dt_P = dt[:, None], dt[:, None, None]
    f = model.derivatives
    k1 = f(x, thrust)
    k2 = f(x + 0.5 * dt_x * k1, thrust)
    k3 = f(x + 0.5 * dt_x * k2, thrust)
    k4 = f(x + dt_x * k3, thrust)
    x_next = x + (dt_x / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    A = model.jacobian(x, thrust) * dt_P
    identity = np.eye(x.shape[-1])
    Phi = identity + A @ (identity + A @ (identity / 2.0 + A @ (identity / 6.0 + A / 24.0)))
    P_next = Phi @ P @ _transpose(Phi) + process_noise_density * dt_P
    return x_next, 0.5 * (P_next + _transpose(P_next))


def extrapolate(model, x, dt, thrust):
    """x + dt f(x, thrust): the last posterior carried to the output's time by one Euler step of
    the model (x itself where dt <= 0). x (n,) with a scalar dt, or a stack (N, n) with dt (N,)."""
    if np.ndim(dt) == 0:
        return x + dt * model.derivatives(x, thrust) if dt > 0 else x
    dt = np.asarray(dt, dtype=float)
    moved = dt > 0
    if not moved.any():
        return x
    return np.where(moved[:, None], x + dt[:, None] * model.derivatives(x, thrust), x)


def world_velocity(x):
    """eta_dot = J(psi) nu = [c u - s v, s u + c v, r] of a state x (n,) or a stack (N, n)."""
    c, s = _cos_sin(x[..., 2])
    return _stack(c * x[..., 3] - s * x[..., 4], s * x[..., 3] + c * x[..., 4], x[..., 5])


def update(x, P, z, H, R):
    """Kalman correction with measurement z = H x + v, v ~ N(0, R); returns (x, P, innovation).

    S = H P H^T + R, K = P H^T S^-1, x <- x + K (z - H x), and the Joseph form
    P <- (I - K H) P (I - K H)^T + K R K^T (symmetric and positive semi-definite whatever K's
    rounding), symmetrised. Broadcasts over a leading axis of vehicles (x (N, n), P (N, n, n),
    z (N, m); H and R shared).
    """
    innovation = z - _matvec(H, x)
    PHt = P @ H.T
    S = H @ PHt + R
    K = _transpose(np.linalg.solve(_transpose(S), _transpose(PHt)))  # P H^T S^-1 (S symmetric)
    x_next = x + _matvec(K, innovation)
    I_KH = np.eye(x.shape[-1]) - K @ H
    P_next = I_KH @ P @ _transpose(I_KH) + K @ R @ _transpose(K)
    return x_next, 0.5 * (P_next + _transpose(P_next)), innovation


def reset_components(x, P, z, indices, R):
    """Initialise components ``indices`` of the estimate from a measurement: x[indices] = z,
    their covariance = R, uncorrelated with the rest. Returns (x, P). Broadcasts over a leading
    axis of vehicles (x (N, n), P (N, n, n), z (N, m))."""
    x = x.copy()
    P = P.copy()
    x[..., indices] = z
    P[..., indices, :] = 0.0
    P[..., :, indices] = 0.0
    P[(Ellipsis,) + np.ix_(indices, indices)] = R
    return x, P


#: Measurement channel -> (H, indices of the state it measures).
_CHANNELS = {
    POSITION_CHANNEL: (POSITION_MEASUREMENT_MATRIX, [0, 1]),
    HEADING_CHANNEL: (HEADING_MEASUREMENT_MATRIX, [2]),
}


def apply_measurement(x, P, channel, z, initializes, noise_covariances):
    """Correct (x, P) with one measurement of ``channel`` (or initialise from it); x (n,) or a
    stack (N, n) of vehicles that all have a measurement of this channel (z (N, m))."""
    H, indices = _CHANNELS[channel]
    n = x.shape[-1]
    if n != H.shape[1]:  # augmented state: the channels measure the pose only
        H = np.hstack([H, np.zeros((H.shape[0], n - H.shape[1]))])
    R = noise_covariances[channel]
    if initializes:
        return reset_components(x, P, z, indices, R)
    x, P, _ = update(x, P, z, H, R)
    return x, P


#: Columns of a history row: [t, prior x (n), prior P (n^2, row-major), thrust (4)]; for the
#: 6-state filter 47.
HISTORY_ROW_SIZE = 47


def history_row_layout(n: int):
    """(row size, x slice, P slice, thrust slice) of a history row of an n-state filter."""
    return 1 + n + n * n + 4, slice(1, 1 + n), slice(1 + n, 1 + n + n * n), \
        slice(1 + n + n * n, 5 + n + n * n)


def projection_of(model):
    """``model.project`` (x, P) -> (x, P) (NominalOdinModel: the losses onto [0, 1]), or the
    identity for a model without one."""
    return getattr(model, "project", None) or (lambda x, P: (x, P))


def refilter(model, history, start, measurements, process_noise_density, noise_covariances):
    """Re-run the filter from history row ``start`` to the newest row; returns the posterior.

    ``history`` is a (rows, 5 + n + n^2) array of rows [t, x (n), P (n^2, row-major), thrust (4)]
    (n = ``model.state_size``, 6 without the attribute; 47 columns for n = 6) in time
    order: the *prior* (predicted, before that time's corrections) at t, and the thrust held over
    the interval that led to t. Rows start+1... are overwritten in place with the new priors.
    ``measurements`` are (t_m, channel, z, initializes) with t_m >= history[start, 0], sorted by
    time; each is applied at its own time t_m: predict to t_m with the thrust of the interval
    containing it, correct, predict on. Returns (x, P) at the newest row's time, after every
    correction up to it. A model with ``project(x, P)`` (NominalOdinModel: the losses onto
    [0, 1]) has it applied after every prediction and correction, stored priors included.
    """
    n = getattr(model, "state_size", 6)
    project = projection_of(model)
    _, _X, _P, _THRUST = history_row_layout(n)
    x = history[start, _X].copy()
    P = history[start, _P].reshape(n, n).copy()
    pending = list(measurements)
    size = len(history)
    for k in range(start, size):
        if k + 1 < size:
            t_next, thrust_next = history[k + 1, 0], history[k + 1, _THRUST]
        else:
            t_next, thrust_next = math.inf, None
        t_current = history[k, 0]
        while pending and pending[0][0] < t_next:
            t_m, channel, z, initializes = pending.pop(0)
            t_m = max(t_m, t_current)
            if thrust_next is not None:
                x, P = project(*predict(model, x, P, thrust_next, t_m - t_current,
                                        process_noise_density))
                t_current = t_m
            x, P = project(*apply_measurement(x, P, channel, z, initializes,
                                              noise_covariances))
        if thrust_next is None:
            break
        x, P = project(*predict(model, x, P, thrust_next, t_next - t_current,
                                process_noise_density))
        history[k + 1, _X] = x
        history[k + 1, _P] = P.reshape(-1)
    return x, P


def refilter_rows(model, history, starts, log, log_sizes, process_noise_density,
                  noise_covariances):
    """:func:`refilter` for a stack of vehicles whose histories share their times, each from its
    own start row through its own measurements; returns the posteriors (x (N, n), P (N, n, n)).

    ``history`` (N, rows, 5 + n + n^2): vehicle i's rows as ``refilter``'s, ``history[i, k, 0]``
    equal for every i (the vehicles update together); rows start_i + 1... overwritten in place.
    ``starts`` (N,) int: each vehicle's start row. ``log`` (N, L, 5): each vehicle's measurement
    log rows [t_m, channel, z0, z1, initialises] in time order (the first ``log_sizes[i]`` valid);
    those at or after its start row's time are applied, as ``refilter``'s ``measurements``.

    The same schedule as ``refilter``, vectorised over the vehicles with masks: at history row k
    (from the earliest start) the vehicles that have started apply, in turn, their next pending
    measurement before row k + 1's time (predict to t_m, correct: each channel's rows in one
    call), then predict to row k + 1 and store the prior there; a vehicle's arithmetic is the
    single call's (the tests check it equal). The Python loops run over history rows and over
    the measurements pending within one row's interval, never over vehicles.
    """
    n = getattr(model, "state_size", 6)
    project = projection_of(model)
    _, _X, _P, _THRUST = history_row_layout(n)
    vehicles = np.arange(len(starts))
    starts = np.asarray(starts, dtype=int)
    x = history[vehicles, starts, _X].copy()
    P = history[vehicles, starts, _P].reshape(-1, n, n).copy()
    times = history[0, :, 0]
    size = history.shape[1]
    valid = np.arange(log.shape[1])[None, :] < np.asarray(log_sizes)[:, None]
    log_times = np.where(valid, log[:, :, 0], math.inf)
    # Each vehicle's first measurement at or after its start row's time (the log is sorted).
    pointer = np.sum(log_times < times[starts][:, None], axis=1)
    t_current = times[starts].copy()
    padded = np.concatenate([log_times, np.full((len(starts), 1), math.inf)], axis=1)
    for k in range(int(starts.min()), size):
        started = starts <= k
        t_current[started] = times[k]
        t_next = times[k + 1] if k + 1 < size else math.inf
        while True:
            due = started & (padded[vehicles, pointer] < t_next)
            if not due.any():
                break
            rows = np.flatnonzero(due)
            entries = log[rows, pointer[rows]]
            xs, Ps = x[rows], P[rows]
            if k + 1 < size:
                t_m = np.maximum(entries[:, 0], t_current[rows])
                xs, Ps = project(*predict(model, xs, Ps, history[rows, k + 1, _THRUST],
                                          t_m - t_current[rows], process_noise_density))
                t_current[rows] = t_m
            for channel, width in ((POSITION_CHANNEL, 2), (HEADING_CHANNEL, 1)):
                for initializes in (False, True):
                    which = ((entries[:, 1] == channel)
                             & ((entries[:, 4] != 0.0) == initializes))
                    if which.any():
                        xs[which], Ps[which] = project(*apply_measurement(
                            xs[which], Ps[which], channel, entries[which, 2:2 + width],
                            initializes, noise_covariances))
            x[rows], P[rows] = xs, Ps
            pointer[rows] += 1
        if k + 1 >= size:
            break
        rows = np.flatnonzero(started)
        xs, Ps = project(*predict(model, x[rows], P[rows], history[rows, k + 1, _THRUST],
                                  t_next - t_current[rows], process_noise_density))
        x[rows], P[rows] = xs, Ps
        history[rows, k + 1, _X] = xs
        history[rows, k + 1, _P] = Ps.reshape(len(rows), -1)
    return x, P


class ExtendedKalmanFilter(LeafSystem):
    """Extended Kalman filter on the nominal ODIN model, for the observer slot (issue 12, item 4).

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
         measurement in time order (``refilter``): predict to t_m, correct (Joseph form,
         ``update``), predict on through the stored thrusts to t_k. So a delayed measurement,
         even one older than another channel's already applied, gives the estimate the filter
         would have had with it at its timestamp. A measurement older than the history is dropped
         and counted.
    The first measurement of a channel initialises those pose components when
    ``initialize_from_first_measurement``; before any measurement the filter only predicts.

    Input ports:
      position_measurement (2): latest delivered [x, y], m, world frame.
      position_time (1): when it was taken, s.
      position_count (1): deliveries so far (a change means a new measurement).
      heading_measurement (1): latest delivered psi, rad.
      heading_time (1), heading_count (1): as for position.
      thrust_command (4): the commanded (saturated) thrust T1..T4, N.

    Output ports:
      pose_estimate (3): [x, y, psi] (m, m, rad, world), at the current time t.
      world_velocity_estimate (3): eta_dot = J(psi) nu (m/s, m/s, rad/s, world), at t.
        Both extrapolate the last posterior x_N (at t_N) by one Euler step of the nominal model,
        x_N + (t - t_N) f(x_N, T_cmd(t)); they read the state, the time and thrust_command only.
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
      effectiveness_estimate (4, with estimate_thruster_loss): k_hat in [0, 1]; from state.

    Discrete state (all float, updated only by the periodic update):
      group 0, estimate (n + n^2; 42 for n = 6): posterior x and P (row-major) at the last update.
      group 1, bookkeeping (8): [t_N, position count seen, heading count seen, dropped count,
        position initialised, heading initialised, history size, log size].
      group 2, history (capacity x (5 + n + n^2)): rows [t, prior x, prior P, thrust (4)], oldest
        first; capacity = ceil(history_length / prediction_period) + 1.
      group 3, measurement log (2 capacity x 5): rows [t_m, channel, z0, z1, initialises], in
        time order, pruned with the history.

    ``model`` (optional) replaces the nominal ODIN model with any object with ``derivatives(x, u)``
    and ``jacobian(x, u)`` over a 6-state and a 4-input (the tests use a linear one).
    Not scalar-convertible: an estimator of covariances in float; nothing differentiates it.
    """

    _ESTIMATE = 0
    _BOOKKEEPING = 1
    _HISTORY = 2
    _LOG = 3
    _LOG_ROW = 5

    def __init__(self, vehicle: VehicleConfig | None = None,
                 params: ExtendedKalmanFilterConfig | None = None, model=None):
        LeafSystem.__init__(self)
        vehicle = VehicleConfig() if vehicle is None else vehicle
        params = ExtendedKalmanFilterConfig() if params is None else params
        params.validate()
        self.params = dataclasses.replace(params)
        self.model = (NominalOdinModel(vehicle, params.estimate_current,
                                       params.estimate_disturbance,
                                       params.current_reversion_rate, params.current_mean,
                                       params.estimate_thruster_loss)
                      if model is None else model)
        n = self._n = params.state_size()
        if getattr(self.model, "state_size", 6) != n:
            raise ValueError(f"ExtendedKalmanFilter: the model has {self.model.state_size} "
                             f"states, the parameters {n}")
        self._row_size = history_row_layout(n)[0]
        self._process_noise_density = params.process_noise_density_matrix()
        self._noise_covariances = {
            POSITION_CHANNEL: np.diag(np.square(np.array(params.position_noise_std, float))),
            HEADING_CHANNEL: np.array([[float(params.heading_noise_std) ** 2]]),
        }
        self._capacity = params.history_capacity()
        self._project = projection_of(self.model)

        declare_measurement_input_ports(self)
        self.thrust_command_input_port = self.DeclareVectorInputPort("thrust_command", 4)

        initial_P = params.initial_covariance()
        initial_x = np.concatenate([np.array(params.initial_estimate, float), np.zeros(n - 6)])
        self.DeclareDiscreteState(BasicVector(np.concatenate([initial_x, initial_P.reshape(-1)])))
        self.DeclareDiscreteState(8)
        self.DeclareDiscreteState(self._capacity * self._row_size)
        self.DeclareDiscreteState(2 * self._capacity * self._LOG_ROW)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=params.prediction_period, offset_sec=0.0, update=self._update)

        extrapolation_prerequisites = {self.xd_ticket(), self.time_ticket(),
                                       self.thrust_command_input_port.ticket()}
        declare_estimate_output_ports(self, self._calc_pose_estimate,
                                      self._calc_world_velocity_estimate,
                                      extrapolation_prerequisites)
        self.covariance_diagonal_output_port = self.DeclareVectorOutputPort(
            "covariance_diagonal", 6, self._calc_covariance_diagonal,
            prerequisites_of_calc={self.xd_ticket()})
        self.dropped_measurement_count_output_port = self.DeclareVectorOutputPort(
            "dropped_measurement_count", 1, self._calc_dropped_measurement_count,
            prerequisites_of_calc={self.xd_ticket()})
        # The augmented states' estimates, at the last update (from state: no feedthrough, so
        # the force may be fed forward into the allocation without an algebraic loop).
        self.current_estimate_output_port = None
        self.disturbance_estimate_output_port = None
        self.disturbance_force_estimate_output_port = None
        if params.estimate_current:
            self.current_estimate_output_port = self.DeclareVectorOutputPort(
                "current_estimate", 2, self._calc_current_estimate,
                prerequisites_of_calc={self.xd_ticket()})
        if params.estimate_disturbance:
            self.disturbance_estimate_output_port = self.DeclareVectorOutputPort(
                "disturbance_estimate", 3, self._calc_disturbance_estimate,
                prerequisites_of_calc={self.xd_ticket()})
        self.model_force_estimate_output_port = None
        if hasattr(self.model, "model_force"):
            self.model_force_estimate_output_port = self.DeclareVectorOutputPort(
                "model_force_estimate", 3, self._calc_model_force_estimate,
                prerequisites_of_calc={self.xd_ticket()})
        if params.estimate_current or params.estimate_disturbance:
            self.disturbance_force_estimate_output_port = self.DeclareVectorOutputPort(
                "disturbance_force_estimate", 3, self._calc_disturbance_force_estimate,
                prerequisites_of_calc={self.xd_ticket()})
        # The loss states (ThrusterEffectivenessEstimator's port name, for the same consumers).
        self._loss = slice(n - NUM_THRUSTERS, n) if params.estimate_thruster_loss else None
        self.effectiveness_estimate_output_port = None
        if params.estimate_thruster_loss:
            self.effectiveness_estimate_output_port = self.DeclareVectorOutputPort(
                "effectiveness_estimate", NUM_THRUSTERS, self._calc_effectiveness_estimate,
                prerequisites_of_calc={self.xd_ticket()})

    # -- state access -------------------------------------------------------
    def estimate(self, context):
        """(x, P) of the last update, from the context's state."""
        value = context.get_discrete_state(self._ESTIMATE).get_value()
        n = self._n
        return np.array(value[:n]), np.array(value[n:]).reshape(n, n)

    def _read_history(self, context, size):
        return np.array(context.get_discrete_state(self._HISTORY).get_value()).reshape(
            self._capacity, self._row_size)[:size]

    def _read_log(self, context, size):
        return np.array(context.get_discrete_state(self._LOG).get_value()).reshape(
            2 * self._capacity, self._LOG_ROW)[:size]

    @staticmethod
    def _log_measurements(rows):
        """Log rows [t_m, channel, z0, z1, initialises] as refilter's (t_m, channel, z, init)."""
        return [(row[0], int(row[1]),
                 row[2:4].copy() if int(row[1]) == POSITION_CHANNEL else row[2:3].copy(),
                 bool(row[4])) for row in rows]

    # -- the update -----------------------------------------------------------
    def _update(self, context, discrete_state):
        t = context.get_time()
        x, P = self.estimate(context)
        (t_last, position_seen, heading_seen, dropped, position_initialized,
         heading_initialized, history_size, log_size) = \
            context.get_discrete_state(self._BOOKKEEPING).get_value()
        history = self._read_history(context, int(history_size))
        log = self._read_log(context, int(log_size))
        thrust = np.array(self.thrust_command_input_port.Eval(context))

        # 1-2. Predict to t (not before the first update: the initial estimate is valid then).
        if len(history):
            x, P = self._project(*predict(self.model, x, P, thrust, t - t_last,
                                          self._process_noise_density))
        history = np.vstack([history, np.concatenate([[t], x, P.reshape(-1), thrust])])
        t_oldest_kept = t - self.params.history_length - 1e-9 * self.params.prediction_period
        first_kept = max(len(history) - self._capacity,
                         int(np.searchsorted(history[:, 0], t_oldest_kept)))
        history = history[first_kept:]

        # 3. New measurements (the newest of each channel); those older than the history are
        # dropped; the rest join the log in time order. A channel's first accepted measurement
        # initialises its pose components (if so configured).
        t_oldest = history[0, 0]
        initialized = [position_initialized, heading_initialized]
        seen = [position_seen, heading_seen]
        accepted = []
        for channel, (count_port, time_port, value_port) in enumerate((
                (self.position_count_input_port, self.position_time_input_port,
                 self.position_measurement_input_port),
                (self.heading_count_input_port, self.heading_time_input_port,
                 self.heading_measurement_input_port))):
            count = count_port.Eval(context)[0]
            if count == seen[channel]:
                continue
            seen[channel] = count
            t_m = min(time_port.Eval(context)[0], t)
            if t_m < t_oldest:
                dropped += 1
                continue
            initializes = (self.params.initialize_from_first_measurement
                           and not initialized[channel])
            initialized[channel] = 1.0
            accepted.append((t_m, channel, np.array(value_port.Eval(context)), initializes))
        position_seen, heading_seen = seen
        position_initialized, heading_initialized = initialized
        log = log[log[:, 0] >= t_oldest]
        if accepted:
            new_rows = np.zeros((len(accepted), self._LOG_ROW))
            for row, (t_m, channel, z, initializes) in zip(new_rows, accepted):
                row[:2] = (t_m, channel)
                row[2:2 + len(z)] = z
                row[4] = float(initializes)
            log = np.vstack([log, new_rows])
            log = log[np.lexsort((log[:, 1], log[:, 0]))]  # by time, then channel
            t_first = min(m[0] for m in accepted)
            start = int(np.searchsorted(history[:, 0], t_first, side="right")) - 1
            x, P = refilter(self.model, history, start,
                            self._log_measurements(log[log[:, 0] >= history[start, 0]]),
                            self._process_noise_density, self._noise_covariances)

        # Write back.
        discrete_state.set_value(self._ESTIMATE, np.concatenate([x, P.reshape(-1)]))
        discrete_state.set_value(self._BOOKKEEPING, np.array(
            [t, position_seen, heading_seen, dropped, position_initialized, heading_initialized,
             len(history), len(log)], dtype=float))
        history_rows = np.zeros((self._capacity, self._row_size))
        history_rows[:len(history)] = history
        discrete_state.set_value(self._HISTORY, history_rows.reshape(-1))
        log_rows = np.zeros((2 * self._capacity, self._LOG_ROW))
        log_rows[:len(log)] = log
        discrete_state.set_value(self._LOG, log_rows.reshape(-1))
        return EventStatus.Succeeded()

    # -- outputs --------------------------------------------------------------
    def extrapolated_state(self, context) -> np.ndarray:
        """x_N + (t - t_N) f(x_N, T_cmd(t)): the estimate at the context's time."""
        x, _ = self.estimate(context)
        bookkeeping = context.get_discrete_state(self._BOOKKEEPING).get_value()
        dt = context.get_time() - bookkeeping[0] if bookkeeping[6] > 0 else 0.0
        if dt > 0:
            x = extrapolate(self.model, x, dt, self.thrust_command_input_port.Eval(context))
        return x

    def _calc_pose_estimate(self, context, output):
        output.SetFromVector(self.extrapolated_state(context)[:3])

    def _calc_world_velocity_estimate(self, context, output):
        output.SetFromVector(world_velocity(self.extrapolated_state(context)))

    def _calc_covariance_diagonal(self, context, output):
        output.SetFromVector(np.diag(self.estimate(context)[1])[:6].copy())

    def _calc_current_estimate(self, context, output):
        output.SetFromVector(self.estimate(context)[0][6:8])

    def _calc_disturbance_estimate(self, context, output):
        start = self._n - 3 - (0 if self._loss is None else NUM_THRUSTERS)
        output.SetFromVector(self.estimate(context)[0][start:start + 3])

    def _calc_effectiveness_estimate(self, context, output):
        output.SetFromVector(self.estimate(context)[0][self._loss])

    def _calc_model_force_estimate(self, context, output):
        output.SetFromVector(self.model.model_force(self.estimate(context)[0]))

    def _calc_disturbance_force_estimate(self, context, output):
        output.SetFromVector(self.model.disturbance_force(self.estimate(context)[0]))

    def _calc_dropped_measurement_count(self, context, output):
        output.SetFromVector([context.get_discrete_state(self._BOOKKEEPING).get_value()[3]])

    # -- port getters ---------------------------------------------------------
    def get_thrust_command_input_port(self):
        return self.thrust_command_input_port

    def get_pose_estimate_output_port(self):
        return self.pose_estimate_output_port

    def get_world_velocity_estimate_output_port(self):
        return self.world_velocity_estimate_output_port

    def get_covariance_diagonal_output_port(self):
        return self.covariance_diagonal_output_port
