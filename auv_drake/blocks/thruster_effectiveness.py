"""Online thruster-effectiveness estimation and fault detection.

The paper's fault model is ``tau = B (I - K) u`` with ``K = diag(k_1, .., k_n)``, ``k_i`` in [0, 1]
(Eq. 1-5, docs/paper.md §1, §3). This block estimates ``k`` from what was sent (the thrust command
``u``) and the vehicle's motion (the pose, or the observer's velocity estimate), with the nominal
plant model of Eq. 1 and an estimated ocean current ``V_c``:

    M nu_dot = B u - B diag(u) k + h(nu, nu - J(psi)^T V_c)                       (Eq. 1)

``h`` the hydrodynamic force (``auv_drake.model.vehicle.hydrodynamic_force``). Why this
regression: the controller's F_hat absorbs the fault itself (the network learns -G K u), so a
residual against F_hat shrinks as the network adapts; the nominal model does not adapt, so its
residual keeps the whole loss. For the same reason the velocity comes by default from the pose
(``velocity_source: pose``, ``nu = J(psi)^T`` times the pose's difference over one period), not
from the observer: the observer's velocity estimate is driven by its own model (told the command
and fed F_hat), and for a few tenths of a second after a jump its acceleration is still the
model's, which blurs which thruster failed (docs/faults.md gives the hypotheses' figures both
ways).
``velocity_source: observer`` uses ``eta_dot_hat`` (for a noisy pose).

Per sample (period T; the command read at t is the one held over the past period) the equation
is taken over one period, ``M (nu_b - nu_a) / T - B u - h(nu_mid, V_hat) + J_c V_hat =
-B diag(u) k + J_c V_c`` (``nu_a``, ``nu_b`` the velocities one period apart, ``u`` the command
held between them, averaged over the two half-periods for the pose's mid-period velocities,
``nu_mid`` their mean, ``J_c = dh/dV_c`` at the estimate: an extended Kalman filter), three
equations for the state

    x = [k_1..k_n, m_x, m_y, d_x, d_y],   V_c = m + d (world frame),

with the losses a random walk (standard deviation ``loss_random_walk`` per sqrt(s)): a Kalman
filter on a random walk is recursive least squares with *additive* forgetting, and that is the
point. Exponential forgetting discounts old data by age only, so strongly excited old data keep
their weight against weakly excited new data and the estimate of a drifting loss lags by as much
as the excitation dropped; a random walk caps what any old data can still say. The current is a
slowly learnt mean ``m`` plus a first-order Gauss-Markov fluctuation ``d`` (Eq. 36: time constant
``current_fluctuation_time_constant``, standard deviations ``current_fluctuation_std`` along and
across the mean's direction, the across one widened by the uncertainty of that direction):
the fluctuation is most of the surge/sway equations' error, and
the paper's current only changes speed along a fixed direction, so modelling it leaves the
cross-current component of surge/sway and the yaw equation (no current term) nearly clean.

Isolation (a bank of single-fault hypotheses): the filter's slow random walk follows drifts, not
jumps. An innovation ``r`` (covariance ``S``) with ``r^T S^-1 r > innovation_gate`` is not used by
the filter: left to it, a jump would be spread within a few samples over every loss whose column
is correlated with the right one's (on ODIN, thrusters 1 and 3, 2 and 4 have nearly the same
surge/sway columns under the pseudo-inverse allocation). From the first gated sample on, for each
thruster j the sums ``a_j = sum s_j^T S^-1 r``, ``b_j = sum s_j^T S^-1 s_j`` (``s_j`` its column of
the
measurement matrix) and ``E = sum r^T S^-1 r`` give the generalised likelihood ratio of "thruster
j's loss jumped by delta_j" (the change time taken as the first gated sample): ``delta_j = a_j /
b_j`` clipped so that ``k_hat_j + delta_j`` stays in [0, 1], ``ell_j = 2 a_j delta_j - b_j
delta_j^2``, and the fraction of the innovations' energy it explains, ``ell_j / E``. Once the
gate has been shut for ``confirmation_time``, the best hypothesis explains at least
``explained_fraction``, beats the second best by ``isolation_margin`` in ell and ``|delta| >=
minimum_jump``, thruster j alone is reset: ``k_hat_j += delta_j``, its variance set to
``reset_std^2`` and its covariances cleared, and the filter resumes: the new residual then goes to
j (the only uncertain loss), so a healthy thruster is not dragged along and flags follow the
estimates. If no hypothesis wins within ``maximum_gated_time``, every loss's variance is reset
instead (a fault no single thruster explains).

Before ``start_time`` nothing runs; until ``detection_start_time`` the losses are held at 0 (the
start-up saturates the thrusters and the observer converges) and only the current is learnt; no
flag rises before it. A flagged thruster past ``dead_threshold`` that is no longer commanded
(``|u_i| < minimum_command``, e.g. the fault-aware allocation switched it off) is set to
``k_hat_i = 1`` and frozen there (no random walk) until it is commanded again. Estimates are
projected after each update: k onto [0, 1], the current onto ``|V| <= max_current_speed``.

Fault flags: flag i rises once ``k_hat_i > raise_threshold`` has held for ``raise_hold_time`` and
falls when ``k_hat_i < clear_threshold`` (hysteresis; ``clear_threshold < raise_threshold``).
"""

import dataclasses
from typing import List

import numpy as np
from pydrake.systems.framework import LeafSystem

from auv_drake.blocks.stacked import batch_rows, check_batch_size
from auv_drake.model.validation import (
    MAX_GAIN, MAX_PERIOD, MAX_SPEED, MAX_TIME, MIN_NOISE, MIN_PERIOD, check_bool, check_choice,
    check_number, check_vector, validated_copy)
from auv_drake.model.effectiveness_model import kalman_update, single_fault_hypotheses
from auv_drake.model.rows import (
    all_vehicles, any_vehicle, dot_rows, matvec_rows, solve_rows, trailing_axis, transpose_rows,
    vecmat_rows, where_rows)
from auv_drake.model.vehicle import VehicleConfig, hydrodynamic_force, rotation_matrix

VELOCITY_SOURCES = ("pose", "observer")
#: The filter's states besides the n losses: x = [k_1..k_n, m_x, m_y, d_x, d_y].
NUM_CURRENT_STATES = 4


@dataclasses.dataclass
class ThrusterEffectivenessEstimatorConfig:
    """Parameters of ``ThrusterEffectivenessEstimator`` (units in each comment)."""

    # Build and wire the estimator (false: no block, the paper's loop).
    enabled: bool = False
    # Sample period, s (the controller's 0.01 s).
    period: float = 0.01
    # Random walk of each loss, 1/sqrt(s) (> 0): the additive forgetting of the filter.
    loss_random_walk: float = 0.015
    # Exponential forgetting of the losses' covariance per sample, in (0, 1] (1: none, the
    # random walk alone forgets).
    forgetting_factor: float = 1.0
    # Prior standard deviation of each loss when detection starts, and the cap on it (an
    # unexcited thruster's variance grows to it, not beyond), (0, 1]. The prior is small: at
    # detection start the current's fluctuation estimate can still be a few tenths of a m/s
    # off, and a wide loss prior takes that as losses (docs/faults.md: a false flag); a real
    # jump is the hypotheses' business, a drift the random walk's.
    initial_loss_std: float = 0.02
    maximum_loss_std: float = 0.5
    # Prior standard deviation of each component of the current's mean, m/s (> 0), and its
    # random walk, m/s/sqrt(s) (>= 0; 0: a constant mean, the paper's current).
    current_mean_std: float = 0.5
    current_mean_random_walk: float = 0.0
    # The current's fluctuation (Eq. 36): time constant, s (> 0), and standard deviation along
    # and across the direction of the estimated mean, m/s (each > 0).
    current_fluctuation_time_constant: float = 0.33
    current_fluctuation_std: List[float] = dataclasses.field(
        default_factory=lambda: [0.14, 0.003])
    # Where the velocity comes from: "pose" (differences of the pose input: exact when the pose
    # measurement is, as in the paper's case; the observer's velocity estimate follows its own
    # model, told the pre-fault thrust, for a few tenths of a second after a jump, which blurs
    # which thruster failed) or "observer" (the world_velocity_estimate input: for a noisy pose).
    velocity_source: str = "pose"
    # Standard deviation of each equation's error [X (N), Y (N), N (N m)], > 0: the observer's
    # velocity-estimate error over one period (surge and sway carry more of it than yaw).
    equation_noise: List[float] = dataclasses.field(default_factory=lambda: [0.3, 0.3, 0.01])
    # Before this time nothing runs, s (>= 0).
    start_time: float = 1.0
    # Before this time the losses are held at 0 and no flag can rise, s (>= start_time): the
    # start-up saturates the thrusters and the observer's estimate is still converging, so the
    # first seconds only learn the current.
    detection_start_time: float = 5.0
    # Isolation of a jump (module doc): the gate on r^T S^-1 r (> 0); the longest a jump is
    # weighed before every loss is reset, s (> 0); how long it is weighed at least, s (>= 0);
    # the fraction of the innovations' energy the winning hypothesis explains, (0, 1], and its
    # margin over the second best in ell (twice the log-likelihood ratio, >= 0: the yaw
    # equation carries most of the energy, and the surge/sway that tell 1 from 3 and 2 from 4
    # add a small fraction of it but many times the noise); the smallest jump acted on,
    # (0, 1]; the standard deviation given to the isolated loss, (0, 1].
    innovation_gate: float = 100.0
    maximum_gated_time: float = 1.0
    confirmation_time: float = 0.05
    explained_fraction: float = 0.6
    isolation_margin: float = 100.0
    minimum_jump: float = 0.25
    reset_std: float = 0.5
    # A thruster whose |command| is below this carries no information on its loss, N (>= 0).
    minimum_command: float = 2.0
    # The current estimate is kept within this speed, m/s (> 0).
    max_current_speed: float = 3.0
    # Flag raised once k_hat > raise_threshold for raise_hold_time s; cleared below
    # clear_threshold (0 <= clear_threshold < raise_threshold <= 1).
    raise_threshold: float = 0.4
    clear_threshold: float = 0.2
    raise_hold_time: float = 0.2
    # A flagged thruster whose k_hat exceeds this when its command drops below minimum_command is
    # set to k_hat = 1 and frozen there (0 < dead_threshold <= 1; 1 disables it): a fault-aware
    # allocation stops commanding a thruster it believes dead before the estimate reaches 1.
    dead_threshold: float = 0.6

    def validate(self, key: str = "") -> None:
        """Raises ValueError naming the field if a value is unusable."""
        name = key or type(self).__name__
        check_bool(f"{name}.enabled", self.enabled)
        check_number(f"{name}.period", self.period, 0, strict=True, floor=MIN_PERIOD,
                     ceiling=MAX_PERIOD)
        check_choice(f"{name}.velocity_source", self.velocity_source, VELOCITY_SOURCES)
        check_number(f"{name}.loss_random_walk", self.loss_random_walk, 0, strict=True,
                     floor=MIN_NOISE, ceiling=1.0)
        check_number(f"{name}.forgetting_factor", self.forgetting_factor, 0, strict=True,
                     maximum=1)
        check_number(f"{name}.initial_loss_std", self.initial_loss_std, 0, strict=True,
                     maximum=1)
        check_number(f"{name}.maximum_loss_std", self.maximum_loss_std,
                     self.initial_loss_std, maximum=1,
                     reason=f"must be >= initial_loss_std ({self.initial_loss_std})")
        check_number(f"{name}.current_mean_std", self.current_mean_std, 0, strict=True,
                     floor=MIN_NOISE, ceiling=MAX_SPEED)
        check_number(f"{name}.current_mean_random_walk", self.current_mean_random_walk, 0,
                     ceiling=MAX_SPEED)
        check_number(f"{name}.current_fluctuation_time_constant",
                     self.current_fluctuation_time_constant, 0, strict=True,
                     floor=MIN_PERIOD, ceiling=MAX_TIME)
        check_vector(f"{name}.current_fluctuation_std", self.current_fluctuation_std, 2,
                     labels="along, across", minimum=0, strict=True,
                     floor=MIN_NOISE, ceiling=MAX_SPEED)
        check_vector(f"{name}.equation_noise", self.equation_noise, 3, labels="X, Y, N",
                     minimum=0, strict=True, floor=MIN_NOISE, ceiling=MAX_GAIN)
        check_number(f"{name}.start_time", self.start_time, 0, ceiling=MAX_TIME)
        check_number(f"{name}.detection_start_time", self.detection_start_time,
                     self.start_time, reason=f"must be >= start_time ({self.start_time} s)",
                     ceiling=MAX_TIME)
        check_number(f"{name}.innovation_gate", self.innovation_gate, 0, strict=True,
                     ceiling=MAX_GAIN)
        check_number(f"{name}.maximum_gated_time", self.maximum_gated_time, 0, strict=True,
                     ceiling=MAX_TIME)
        check_number(f"{name}.confirmation_time", self.confirmation_time, 0,
                     maximum=self.maximum_gated_time,
                     reason=f"must be <= maximum_gated_time ({self.maximum_gated_time} s)")
        check_number(f"{name}.explained_fraction", self.explained_fraction, 0, strict=True,
                     maximum=1)
        check_number(f"{name}.isolation_margin", self.isolation_margin, 0, ceiling=MAX_GAIN)
        check_number(f"{name}.minimum_jump", self.minimum_jump, 0, strict=True, maximum=1)
        check_number(f"{name}.reset_std", self.reset_std, 0, strict=True, maximum=1)
        check_number(f"{name}.minimum_command", self.minimum_command, 0, ceiling=MAX_GAIN)
        check_number(f"{name}.max_current_speed", self.max_current_speed, 0, strict=True,
                     ceiling=MAX_SPEED)
        check_number(f"{name}.raise_threshold", self.raise_threshold, 0, maximum=1)
        check_number(f"{name}.clear_threshold", self.clear_threshold, 0, maximum=1)
        if not self.clear_threshold < self.raise_threshold:
            raise ValueError(f"{name}.clear_threshold must be below raise_threshold "
                             f"({self.raise_threshold}) for hysteresis, got "
                             f"{self.clear_threshold}")
        check_number(f"{name}.raise_hold_time", self.raise_hold_time, 0, ceiling=MAX_TIME)
        check_number(f"{name}.dead_threshold", self.dead_threshold, 0, strict=True, maximum=1)


def _entry(vector, index):
    """Entry ``index`` of one vehicle's (k,) vector (a scalar), or its column of an (N, k)
    batch."""
    return vector[index] if vector.ndim == 1 else vector[..., index]


def _heading(pose):
    """psi of a pose: a float for one vehicle, the (N,) column of a batch."""
    return float(pose[2]) if pose.ndim == 1 else pose[..., 2]


class ThrusterEffectivenessEstimator(LeafSystem):
    """Sampled estimator of each thruster's effectiveness loss k_i, with fault flags, for one
    vehicle or N sharing the vehicle and the config (``batch_size``).

    Input ports (N vehicles' vectors stacked: vehicle i's at [i k, (i + 1) k)):
      - ``thrust_command`` (n N, N): the thrust sent (n thrusters, B's columns) (what the observer
        is told without faults). Read at each sample, it is the command held over the past period.
      - ``pose`` (3 N): [x, y, psi] (m, m, rad), the pose the controller uses.
      - ``world_velocity_estimate`` (3 N): the observer's eta_dot_hat (m/s, m/s, rad/s), world
        (read only with ``velocity_source: observer``).
      - ``active`` (N, only when N > 1): 1 to run, 0 to hold the vehicle's state (frozen).
    Output ports (from discrete state, no feedthrough, except the last):
      - ``effectiveness_estimate`` (n N): k_hat_i in [0, 1].
      - ``effectiveness_uncertainty`` (n N): the filter's standard deviation of k_hat_i.
      - ``fault_flags`` (n N): 1 while thruster i is flagged faulty, else 0.
      - ``fault_flag_times`` (n N, s): when flag i last rose, -1 if never.
      - ``current_estimate`` (2 N, m/s): the world current m + d.
      - ``estimated_delivered_thrust`` (n N, N): (1 - k_hat) * thrust_command, element-wise
        (direct feedthrough from ``thrust_command``; the fault-aware observer's input).

    State (one discrete group of S N, period ``config.period``; a vehicle's S-vector, layout
    ``_slices``): the previous nu (3), pose (3) and command (n), a count of the first samples (1),
    the filter's x (n + 4) and covariance ((n + 4)^2), the hypotheses' sums a (n), b (n) and E (1),
    how long innovations have been gated (1, s), a frozen-dead mask (n), flags (n), flag times (n,
    s), time above the raise threshold (n, s); one hypothesis per thruster. The update is
    :meth:`step` on one vehicle's (S,) state, or on the (N, S) rows (each vehicle's branches per-row
    selections).
    """

    def __init__(self, vehicle: VehicleConfig = None,
                 config: ThrusterEffectivenessEstimatorConfig = None, batch_size: int = 1):
        super().__init__()
        self.batch_size = N = check_batch_size(batch_size)
        self._vehicle = vehicle = validated_copy(vehicle, VehicleConfig)
        self._config = config = validated_copy(config, ThrusterEffectivenessEstimatorConfig)
        self._B = vehicle.thruster_matrix_array()
        self.num_thrusters = k = self._B.shape[1]
        self._num_states = n = k + NUM_CURRENT_STATES
        self._losses = slice(0, k)
        self._mean_states = mean_states = slice(k, k + 2)
        self._fluctuation_states = fluctuation_states = slice(k + 2, k + 4)
        self._M = vehicle.mass_matrix()
        self._R = np.diag(np.asarray(config.equation_noise, dtype=float) ** 2)
        self._fluctuation_decay = np.exp(-config.period
                                         / config.current_fluctuation_time_constant)
        # The prediction's constant parts: the mean's random walk, the losses' (per sample).
        self._mean_noise = config.current_mean_random_walk ** 2 * config.period * np.eye(2)
        self._loss_noise_variance = config.loss_random_walk ** 2 * config.period
        self._loss_noise = np.eye(k) * self._loss_noise_variance  # no thruster dead
        self._loss_prior = config.initial_loss_std ** 2 * np.eye(k)
        self._maximum_loss_variance = config.maximum_loss_std ** 2
        self._isotropic_fluctuation = config.current_fluctuation_std[0] ** 2 * np.eye(2)
        self._isotropic_fluctuation.flags.writeable = False
        self._quarter_turn = np.array([-1.0, 1.0])
        sizes = [("nu_previous", 3), ("pose_previous", 3), ("u_previous", k), ("started", 1),
                 ("x", n), ("covariance", n * n),
                 ("hypothesis_a", k), ("hypothesis_b", k), ("hypothesis_energy", 1),
                 ("gated_time", 1), ("dead", k),
                 ("flags", k), ("flag_times", k), ("time_above", k)]
        self._slices = {}
        offset = 0
        for key, size in sizes:
            self._slices[key] = slice(offset, offset + size)
            offset += size
        initial = np.zeros(offset)
        covariance = np.zeros((n, n))
        covariance[mean_states, mean_states] = config.current_mean_std ** 2 * np.eye(2)
        covariance[fluctuation_states, fluctuation_states] = self._fluctuation_covariance(
            np.zeros(2))
        initial[self._slices["covariance"]] = covariance.ravel()
        initial[self._slices["flag_times"]] = -1.0
        self._initial_state = initial
        self._state_index = self.DeclareDiscreteState(np.tile(initial, N))
        speed = config.max_current_speed
        self._lower = np.r_[np.zeros(k), -speed * np.ones(NUM_CURRENT_STATES)]
        self._upper = np.r_[np.ones(k), speed * np.ones(NUM_CURRENT_STATES)]

        self.thrust_command_input_port = self.DeclareVectorInputPort("thrust_command", k * N)
        self.pose_input_port = self.DeclareVectorInputPort("pose", 3 * N)
        self.world_velocity_estimate_input_port = self.DeclareVectorInputPort(
            "world_velocity_estimate", 3 * N)
        self.active_input_port = None if N == 1 else self.DeclareVectorInputPort("active", N)
        state_ticket = {self.xd_ticket()}
        for name, size, of in (
                ("effectiveness_estimate", k, self.estimate_of),
                ("effectiveness_uncertainty", k, self.uncertainty_of),
                ("fault_flags", k, self.flags_of),
                ("fault_flag_times", k, self.flag_times_of),
                ("current_estimate", 2, self.current_of)):
            setattr(self, f"{name}_output_port", self.DeclareVectorOutputPort(
                name, size * N, self._output_of(of), prerequisites_of_calc=state_ticket))
        self.estimated_delivered_thrust_output_port = self.DeclareVectorOutputPort(
            "estimated_delivered_thrust", k * N, self._calc_delivered,
            prerequisites_of_calc={self.xd_ticket(),
                                   self.thrust_command_input_port.ticket()})
        self.DeclarePeriodicDiscreteUpdateEvent(config.period, 0.0, self._update)

    @property
    def config(self) -> ThrusterEffectivenessEstimatorConfig:
        return self._config

    def _fluctuation_covariance(self, current_mean, mean_covariance=None) -> np.ndarray:
        """Covariance of the fluctuation d (2x2): along/across the mean's direction, the
        across part widened by the uncertainty of that direction (``mean_covariance``, the
        mean's 2x2 covariance: a direction known to sigma_theta rad, small, turns sigma_theta
        of the along fluctuation across it; sigma_theta^2 is capped at 1); isotropic at the
        along value while the mean is too small to give a direction. Without the widening, a
        direction still wrong in the first samples makes the filter believe the fluctuation
        cannot move along the true one, the mean's variance collapses there and the mean stops
        learning (docs/faults.md). Broadcasts over a leading axis of vehicles ((N, 2)
        means, (N, 2, 2) covariances -> (N, 2, 2))."""
        along, across = self._config.current_fluctuation_std
        current_mean = np.asarray(current_mean)
        speed = np.hypot(current_mean[..., 0], current_mean[..., 1])
        isotropic = self._isotropic_fluctuation
        small = speed < 0.05
        if all_vehicles(small):
            return isotropic if current_mean.ndim == 1 else np.broadcast_to(
                isotropic, current_mean.shape[:-1] + (2, 2))
        one = current_mean.ndim == 1
        safe = float(speed) if one else np.where(small, 1.0, speed)
        direction = current_mean / (safe if one else safe[..., None])
        normal = direction[..., ::-1] * self._quarter_turn  # [-direction_y, direction_x]
        angle_variance = 0.0
        if mean_covariance is not None:
            angle_variance = np.minimum(
                dot_rows(vecmat_rows(normal, mean_covariance), normal) / safe ** 2, 1.0)
        across_variance = across ** 2 + along ** 2 * angle_variance
        covariance = (along ** 2 * (direction[..., :, None] * direction[..., None, :])
                      + np.asarray(across_variance)[..., None, None]
                      * (normal[..., :, None] * normal[..., None, :]))
        if one:
            return covariance
        return np.where(small[..., None, None], isotropic, covariance)

    def _rows(self, value) -> np.ndarray:
        """A stacked vector as one vehicle's (k,) (itself) or N vehicles' (N, k) rows."""
        return value if self.batch_size == 1 else batch_rows(value, self.batch_size)

    def _state(self, context) -> np.ndarray:
        """The state held in ``context``: (S,) for one vehicle, (N, S); a read-only view."""
        return self._rows(context.get_discrete_state(self._state_index).get_value())

    def states(self, context) -> np.ndarray:
        """The estimator state(s) held in ``context``, (S,) or (N, S), a copy."""
        return self._state(context).copy()

    def _output_of(self, of):
        def calc(context, output):
            output.SetFromVector(of(self._state(context)).reshape(-1))
        return calc

    def _calc_delivered(self, context, output):
        output.SetFromVector(self.delivered_thrust_of(self._state(context), self._rows(
            self.thrust_command_input_port.Eval(context))).reshape(-1))

    # The outputs as functions of one vehicle's discrete-state vector (S,), or of (N, S) rows.

    @property
    def state_size(self) -> int:
        """The length S of this block's discrete-state vector."""
        return self._slices["time_above"].stop

    def estimate_of(self, state) -> np.ndarray:
        """k_hat (n) in a discrete-state vector of this block (e.g. from :meth:`step`)."""
        return np.array(np.asarray(state)[..., self._slices["x"]][..., self._losses])

    def uncertainty_of(self, state) -> np.ndarray:
        """The filter's standard deviation of each k_hat_i (n)."""
        state = np.asarray(state)
        covariance = state[..., self._slices["covariance"]].reshape(
            state.shape[:-1] + (self._num_states, self._num_states))
        variance = np.diagonal(covariance, axis1=-2, axis2=-1)[..., self._losses]
        return np.sqrt(np.maximum(variance, 0.0))

    def flags_of(self, state) -> np.ndarray:
        """The fault flags (n, 0/1) in a discrete-state vector of this block."""
        return np.array(np.asarray(state)[..., self._slices["flags"]])

    def flag_times_of(self, state) -> np.ndarray:
        """When each flag last rose (n, s; -1 if never)."""
        return np.array(np.asarray(state)[..., self._slices["flag_times"]])

    def current_of(self, state) -> np.ndarray:
        """The estimated world current m + d (2, m/s)."""
        x = np.asarray(state)[..., self._slices["x"]]
        return x[..., self._mean_states] + x[..., self._fluctuation_states]

    def delivered_thrust_of(self, state, thrust_command) -> np.ndarray:
        """(1 - k_hat) * thrust_command, element-wise (n, N)."""
        k_hat = np.asarray(state)[..., self._slices["x"]][..., self._losses]
        return (1.0 - k_hat) * thrust_command

    def _hydrodynamics(self, psi, nu, current_world):
        """h(nu, nu_r) and J_c = dh/dV_c (3x2, forward differences) at the current estimate
        (a batch: (N,) psi, (N, 3) nu, (N, 2) current -> (N, 3) and (N, 3, 2))."""
        step = 1e-6
        batch = np.shape(nu)[:-1]
        # The current and its two perturbations as one batch of three: rows of world currents.
        currents = np.zeros(batch + (3, 3))
        currents[..., :, :2] = current_world[..., None, :] if batch else current_world
        currents[..., 1, 0] += step
        currents[..., 2, 1] += step
        if not batch:
            nu_r = nu - currents @ rotation_matrix(psi)
            forces = hydrodynamic_force(self._vehicle, nu[None].repeat(3, axis=0), nu_r)
            return forces[0], (forces[1:] - forces[0]).T / step
        nu_r = nu[..., None, :] - currents @ np.asarray(rotation_matrix(psi))
        forces = hydrodynamic_force(
            self._vehicle, np.repeat(nu.reshape(-1, 3), 3, axis=0),
            nu_r.reshape(-1, 3)).reshape(nu_r.shape)
        return forces[..., 0, :], transpose_rows(forces[..., 1:, :] - forces[..., :1, :]) / step

    def initial_state(self) -> np.ndarray:
        """One vehicle's default discrete state (S,), a copy."""
        return self._initial_state.copy()

    def _update(self, context, discrete_state):
        held = self._state(context)
        state = self.step(  # (step copies the state)
            held, context.get_time(),
            self._rows(self.thrust_command_input_port.Eval(context)),
            self._rows(self.pose_input_port.Eval(context)),
            self._rows(self.world_velocity_estimate_input_port.Eval(context))
            if self._config.velocity_source == "observer" else None)
        if self.batch_size > 1:  # a frozen vehicle holds its state
            active = self.active_input_port.Eval(context) > 0.5
            if not active.all():
                state = np.where(active[:, None], state, held)
        discrete_state.get_mutable_vector(self._state_index).SetFromVector(state.reshape(-1))

    def step(self, state, t, thrust_command, pose, world_velocity_estimate) -> np.ndarray:
        """The discrete update as a function: the next state from ``state`` and the inputs at
        sample time ``t`` (what the periodic event computes; for replays and tests;
        ``world_velocity_estimate`` is read only with ``velocity_source: observer``).

        Broadcasts over a leading axis of vehicles: (N, S) states and (N, k) inputs give the
        (N, S) next states, each row the one-vehicle update (the branches of a vehicle, e.g.
        a gated innovation or an isolated fault, become per-row selections); a one-vehicle
        call, shape (S,), runs the operations it always ran (its per-vehicle conditions
        are scalars, tested as Python booleans)."""
        config = self._config
        s = self._slices
        state = np.array(state, dtype=float)
        u_now = np.asarray(thrust_command, dtype=float)
        pose = np.asarray(pose, dtype=float)
        if t < config.start_time - 1e-9:
            return state
        batch = state.shape[:-1]
        T = config.period
        started = s["started"].start
        samples = state[..., started].copy()
        pose_previous = state[..., s["pose_previous"]].copy()
        state[..., s["pose_previous"]] = pose
        u_previous = state[..., s["u_previous"]].copy()
        state[..., s["u_previous"]] = u_now
        waiting = np.zeros(batch, dtype=bool) if batch else np.False_
        if config.velocity_source == "pose":
            # nu at the middle of the past period from the pose's difference; the equation then
            # spans the two past half-periods (the commands held over them averaged) and h is
            # taken at the sample between them.
            waiting = samples == 0.0
            if all_vehicles(waiting):
                state[..., started] = 1.0
                return state
            state[..., started] = where_rows(waiting, 1.0, samples)
            step = pose - pose_previous
            step[..., 2] = (step[..., 2] + np.pi) % (2.0 * np.pi) - np.pi
            psi = _heading(pose_previous)
            midpoint_rotation = np.asarray(rotation_matrix(psi + 0.5 * _entry(step, 2)))
            nu = matvec_rows(transpose_rows(midpoint_rotation), step / T)
            u = 0.5 * (u_now + u_previous)
            first = samples == 1.0
        else:
            psi = _heading(pose)
            nu = matvec_rows(transpose_rows(np.asarray(rotation_matrix(psi))),
                             np.asarray(world_velocity_estimate, dtype=float))
            u = u_now
            first = samples == 0.0
        if any_vehicle(first):
            state[..., s["nu_previous"]] = where_rows(first, nu, state[..., s["nu_previous"]])
            state[..., started] = where_rows(first, samples + 1.0, state[..., started])
        held = waiting | first  # rows whose update ends here (in a batch, merged at the end)
        if all_vehicles(held):
            return state
        before = state.copy() if any_vehicle(held) else None
        detecting = t >= config.detection_start_time - 1e-9
        n = self._num_states
        losses = self._losses
        mean_states, fluctuation_states = self._mean_states, self._fluctuation_states
        x = state[..., s["x"]].copy()
        covariance = state[..., s["covariance"]].reshape(batch + (n, n)).copy()
        dead = state[..., s["dead"]] > 0.5
        commanded = np.abs(u) >= config.minimum_command
        # Dead: flagged, past dead_threshold and no longer commanded: k_hat = 1, frozen (no
        # random walk, no covariance) until commanded again.
        if not commanded.all():
            newly_dead = (~commanded & (x[..., losses] > config.dead_threshold)
                          & (state[..., s["flags"]] > 0.5))
            dead = (dead | newly_dead) & ~commanded
            x[..., losses][newly_dead] = 1.0
        else:
            dead = np.zeros_like(dead)
        # Prediction: losses a random walk (with optional exponential forgetting), the
        # current's mean a random walk, its fluctuation first-order Gauss-Markov (Eq. 36).
        a = self._fluctuation_decay
        x[..., fluctuation_states] *= a
        # Transition diag(1, .., 1, a, a): covariance rows and columns of d scaled by a.
        covariance[..., fluctuation_states, :] *= a
        covariance[..., :, fluctuation_states] *= a
        noise = np.zeros(batch + (n, n))
        noise[..., mean_states, mean_states] = self._mean_noise
        noise[..., fluctuation_states, fluctuation_states] = (
            (1.0 - a * a) * self._fluctuation_covariance(
                x[..., mean_states], covariance[..., mean_states, mean_states]))
        if detecting:
            # Detection starts: the losses' prior.
            starting = ~np.diagonal(covariance, axis1=-2, axis2=-1)[..., losses].any(axis=-1)
            if any_vehicle(starting):
                covariance[..., losses, losses] = where_rows(
                    starting, self._loss_prior, covariance[..., losses, losses])
            growing = ~dead
            if config.forgetting_factor != 1.0:  # (a factor of 1 leaves the covariance as is)
                scale = np.where(growing, 1.0 / np.sqrt(config.forgetting_factor), 1.0)
                covariance[..., losses, :] *= scale[..., :, None]
                covariance[..., :, losses] *= scale[..., None, :]
            noise[..., losses, losses] = self._loss_noise if not dead.any() else (
                np.eye(self.num_thrusters) * np.where(
                    growing, self._loss_noise_variance, 0.0)[..., None, :])
        covariance += noise
        # Cap each loss's variance (an unexcited thruster's grows to the cap, not beyond).
        variance = np.diagonal(covariance, axis1=-2, axis2=-1)[..., losses]
        too_wide = variance > self._maximum_loss_variance
        if too_wide.any():  # (a factor of 1 leaves the others as they are)
            cap = np.where(too_wide,
                           config.maximum_loss_std / np.sqrt(np.maximum(variance, 1e-300)), 1.0)
            covariance[..., losses, :] *= cap[..., :, None]
            covariance[..., :, losses] *= cap[..., None, :]
        if dead.any():
            dead_rows = np.zeros(batch + (n,), dtype=bool)
            dead_rows[..., losses] = dead
            covariance = np.where(dead_rows[..., :, None] | dead_rows[..., None, :], 0.0,
                                  covariance)
        # Measurement over the past period, linearised about the current estimate (Eq. 1).
        current = x[..., mean_states] + x[..., fluctuation_states]
        nu_previous = state[..., s["nu_previous"]]
        h, current_jacobian = self._hydrodynamics(psi, 0.5 * (nu + nu_previous), current)
        measurement = (matvec_rows(self._M, nu - nu_previous) / T - matvec_rows(self._B, u) - h
                       + matvec_rows(current_jacobian, current))
        H = np.zeros(batch + (3, n))
        if detecting:
            H[..., :, losses] = -self._B * u[..., None, :]
        H[..., :, mean_states] = current_jacobian
        H[..., :, fluctuation_states] = current_jacobian
        innovation = measurement - matvec_rows(H, x)
        HP = H @ covariance
        S = HP @ transpose_rows(H) + self._R
        gated = np.zeros(batch, dtype=bool) if batch else np.False_
        if detecting:
            gated = dot_rows(innovation, solve_rows(S, innovation)) > config.innovation_gate
        prediction = (innovation, HP, S)  # the filter's, unless a reset changes x or P
        if any_vehicle(gated):
            weighed = self._weigh_hypotheses(state, x, covariance, H, innovation, S, dead)
            x_weighed, covariance_weighed, still_gated, sums = weighed
            x = where_rows(gated, x_weighed, x)
            covariance = where_rows(gated, covariance_weighed, covariance)
            for key, value in sums.items():  # the hypotheses' sums, 0 where not gated
                state[..., s[key]] = where_rows(gated, np.reshape(value, np.shape(gated) + (-1,)),
                                                0.0)
            gated = gated & still_gated
            prediction = None
        else:
            for key in ("hypothesis_a", "hypothesis_b", "hypothesis_energy", "gated_time"):
                state[..., s[key]] = 0.0
        filtered = ~gated
        if any_vehicle(filtered):
            x_filtered, covariance_filtered, _, _ = kalman_update(
                x, covariance, H, measurement, self._R, self._lower, self._upper, prediction)
            x = where_rows(filtered, x_filtered, x)
            covariance = where_rows(filtered, covariance_filtered, covariance)
        current = x[..., mean_states] + x[..., fluctuation_states]
        speed = np.hypot(current[..., 0], current[..., 1])
        too_fast = speed > config.max_current_speed
        if any_vehicle(too_fast):
            factor = config.max_current_speed / where_rows(too_fast, speed, 1.0)
            currents = slice(mean_states.start, n)
            x[..., currents] = where_rows(too_fast, x[..., currents] * trailing_axis(factor),
                                          x[..., currents])
        state[..., s["nu_previous"]] = nu
        if detecting:
            self._update_flags(state, t, x[..., losses])
        state[..., s["x"]] = x
        state[..., s["covariance"]] = covariance.reshape(batch + (n * n,))
        state[..., s["dead"]] = dead
        if before is not None:
            state = where_rows(held, before, state)
        return state

    def _weigh_hypotheses(self, state, x, covariance, H, innovation, S, dead):
        """One gated sample for the bank of single-fault hypotheses (module doc). Returns (x,
        covariance, still gated, the hypotheses' sums {state key: value}): a reset opens the
        gate for this sample's filter update. Broadcasts over a leading axis of vehicles (the
        caller keeps the rows of the gated ones)."""
        config = self._config
        s = self._slices
        losses = self._losses
        columns = H[..., :, losses]
        weighted = np.linalg.solve(S, columns)
        a = state[..., s["hypothesis_a"]] + matvec_rows(transpose_rows(weighted), innovation)
        b = state[..., s["hypothesis_b"]] + np.sum(columns * weighted, axis=-2)
        energy = (state[..., s["hypothesis_energy"].start]
                  + dot_rows(innovation, solve_rows(S, innovation)))
        gated_for = state[..., s["gated_time"].start] + config.period
        delta, ell = single_fault_hypotheses(a, b, x[..., losses])
        explained = ell / trailing_axis(energy)
        order = np.argsort(explained, axis=-1)
        best, second = order[..., -1:], order[..., -2:-1]
        pick = lambda values, index: np.take_along_axis(values, index, -1)[..., 0]  # noqa
        isolated = ((gated_for >= config.confirmation_time - 1e-9)
                    & (pick(explained, best) >= config.explained_fraction)
                    & (pick(ell, best) - np.maximum(pick(ell, second), 0.0)
                       >= config.isolation_margin)
                    & (np.abs(pick(delta, best)) >= config.minimum_jump))
        is_best = np.arange(self.num_thrusters) == best
        timed_out = ~isolated & (gated_for > config.maximum_gated_time + 1e-9)
        # The losses reset: the isolated one, or every live one once gated too long.
        reset = (trailing_axis(isolated) & is_best) | (trailing_axis(timed_out) & ~dead)
        if np.any(isolated):
            x = x.copy()
            x[..., losses] = np.where(trailing_axis(isolated) & is_best,
                                      np.clip(x[..., losses] + delta, 0.0, 1.0), x[..., losses])
        any_reset = np.any(reset, axis=-1)
        if np.any(any_reset):
            rows = np.zeros(reset.shape[:-1] + (self._num_states,), dtype=bool)
            rows[..., losses] = reset
            covariance = np.where(rows[..., :, None] | rows[..., None, :], 0.0, covariance)
            covariance = np.where(np.eye(self._num_states, dtype=bool) & rows[..., None, :],
                                  config.reset_std ** 2, covariance)
            a = np.where(trailing_axis(any_reset), 0.0, a)
            b = np.where(trailing_axis(any_reset), 0.0, b)
            energy = np.where(any_reset, 0.0, energy)
            gated_for = np.where(any_reset, 0.0, gated_for)
        sums = {"hypothesis_a": a, "hypothesis_b": b, "hypothesis_energy": energy,
                "gated_time": gated_for}
        return x, covariance, ~any_reset, sums

    def _update_flags(self, state, t, k_hat):
        """Flags with hysteresis and a hold time (in place on ``state``, (S,) or (N, S))."""
        config = self._config
        s = self._slices
        above = np.where(k_hat > config.raise_threshold,
                         state[..., s["time_above"]] + config.period, 0.0)
        state[..., s["time_above"]] = above
        flags = state[..., s["flags"]]  # views: set in place
        rise = (flags == 0.0) & (above >= config.raise_hold_time - 1e-9)
        if rise.any():
            flags[rise] = 1.0
            state[..., s["flag_times"]][rise] = t
        flags[(flags == 1.0) & (k_hat < config.clear_threshold)] = 0.0
