"""The extended Kalman filter's math: the nominal ODIN model, the prediction and the correction,
for one vehicle or a stack (the history and log bookkeeping and the replay of delayed fixes:
``auv_drake.model.ekf_history``).

The Drake block is ``auv_drake.blocks.ekf.ExtendedKalmanFilter`` (its docstring gives the
filter's equations, update order and state layout): its outputs call these functions with one
vehicle (shapes (k,)) or a stack (N, k); its update is ``ekf_history``'s, which inlines the
nominal model's compiled prediction and correction (or, for another model, runs
:func:`predict` and its ``project``).

The model interface (``model.derivatives(x, thrust) -> (n,)``, ``model.jacobian(x, thrust) ->
(n, n)``) is met by :class:`NominalOdinModel`, Eq. 1 with the estimated current and losses, in
closed form; a test may drive the same code with a linear model.
"""

import math

import numpy as np

from auv_drake.model.batch_math import vector_of
from auv_drake.model.rows import matvec_rows, transpose_rows
from auv_drake.model.thruster_layout import default_num_thrusters
from auv_drake.model.validation import MAX_FREQUENCY, MAX_SPEED, check_config, check_number, \
    check_vector
from auv_drake.model.vehicle import (
    VehicleConfig, diagonal_hydrodynamic_force, hydrodynamic_parameters, kinematics, mass_matrix,
    relative_velocity_terms)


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
# The filter's math takes one vehicle (x (n,), P (n, n), thrust (k,), k thrusters) or a stack
# (x (N, n), P (N, n, n), thrust (N, k); the N-vehicle filter). These helpers keep a one-vehicle
# call on exactly the operations it ran before (math.cos, M @ v, A.T) and give a stack the same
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


class NominalOdinModel:
    """The nominal ODIN model of the filter: Eq. 1 driven by the commanded thrust (with the
    estimated current and losses when the filter has those states).

    f(x, thrust) = [J(psi) nu; M^-1 (B (I - K) thrust - C_RB(nu) nu - C_A(nu_r) nu_r - D(nu_r)
    nu_r) (+ b)], x = [eta; nu (; V_cx, V_cy) (; b) (; k)], nu_r = nu - J(psi)^T V_c (nu without
    the current state), K = diag(k) (0 without the loss states). f is built from the plant's
    closed forms for a diagonal vehicle (``auv_drake.model.vehicle``'s ``kinematics``,
    ``relative_velocity_terms``, ``diagonal_hydrodynamic_force``, compiled by
    ``auv_drake.model.ekf_kernels``) and the Jacobian F = df/dx is written out from them, in
    floats: one filter step calls f four times and F once. The tests check f against
    ``plant_state_derivatives`` and F against AutoDiffXd through it, with and without a current
    and losses.
    """

    def __init__(self, vehicle: VehicleConfig, estimate_current: bool = False,
                 estimate_disturbance: bool = False, current_reversion_rate: float = 0.0,
                 current_mean=(0.0, 0.0), estimate_thruster_loss: bool = False):
        check_config(vehicle)
        refusal = diagonal_model_refusal(vehicle)
        if refusal:
            raise ValueError(refusal)
        self._vehicle = vehicle
        # Constant parts of Eq. 1, computed once (the filter calls f ~10 times a step).
        self._thruster_matrix = vehicle.thruster_matrix_array()
        self._mass_matrix = mass_matrix(vehicle)
        self._mass_matrix_inverse = np.linalg.inv(self._mass_matrix)
        # Augmented states (ExtendedKalmanFilterConfig.estimate_current / estimate_disturbance):
        # x = [eta, nu, (V_cx, V_cy), (b_u, b_v, b_r), (k_1..k_n)], n = B's columns.
        self.num_thrusters = self._thruster_matrix.shape[1]
        self.estimate_current = bool(estimate_current)
        self.estimate_disturbance = bool(estimate_disturbance)
        self.estimate_thruster_loss = bool(estimate_thruster_loss)
        self._current = slice(6, 8) if self.estimate_current else None
        start = 6 + 2 * self.estimate_current
        self._disturbance = slice(start, start + 3) if self.estimate_disturbance else None
        start += 3 * self.estimate_disturbance
        self.loss = (slice(start, start + self.num_thrusters) if self.estimate_thruster_loss
                     else None)
        self.state_size = start + self.num_thrusters * self.estimate_thruster_loss
        # The current state's mean reversion (ExtendedKalmanFilterConfig.current_reversion_rate).
        self._current_reversion_rate = check_number("current_reversion_rate",
                                                    current_reversion_rate, 0.0,
                                                    ceiling=MAX_FREQUENCY)
        self._current_mean = np.array(check_vector("current_mean", current_mean, 2,
                                                   minimum=-MAX_SPEED, maximum=MAX_SPEED),
                                      dtype=float)
        # The compiled kernels' constants (auv_drake.model.ekf_kernels' layout). The module is
        # imported here, not at the top: a run without the filter does not load the compiler.
        from auv_drake.model import ekf_kernels
        self._kernels = ekf_kernels
        self._hydro = np.array(hydrodynamic_parameters(vehicle), dtype=float)
        self._layout = np.array([-1 if group is None else group.start for group in (
            self._current, self._disturbance, self.loss)], dtype=np.int64)
        self._reversion = np.array([self._current_reversion_rate, *self._current_mean])

    def load_kernels(self, stacked: bool = False):
        """Load (or, the first time on a machine, compile) the kernels one vehicle's filter
        calls (``stacked``: a stack's), so that the build pays for it rather than the first
        output; the update's own kernel, which inlines the prediction and correction, is
        ``ekf_history``'s."""
        n, k = self.state_size, self.num_thrusters
        # The groups as the discrete state gives them: read-only views, a stack's x a strided
        # view of its estimate rows.
        held = np.zeros((2, n + n * n)), np.zeros(BOOKKEEPING_SIZE)
        for group in held:
            group.setflags(write=False)
        if stacked:
            self.disturbance_force(held[0][:, :n])
            self.extrapolated_pose(held[0][:, :n], np.ones(2))
            self.derivatives(np.zeros((1, n)), np.zeros((1, k)))
        else:
            held = held[0][0], held[1]
            self.pose_estimate_of(*held, 0.0, T_LAST, HISTORY_SIZE)
            self.world_velocity_estimate_of(*held, 0.0, T_LAST, HISTORY_SIZE, np.zeros(k))
            self.extrapolated_pose(held[0][:n], 1e-3)
            self.disturbance_force(held[0][:n])
            self.extrapolated_pose(np.zeros(n), 1e-3)
            self.derivatives(np.zeros(n), np.zeros(k))

    def _relative_velocity_terms(self, state):
        """(c, s, u_r, v_r, current offset terms) of nu_r = nu - J(psi)^T [V_cx, V_cy, 0]."""
        x = state if state.ndim == 1 else _components(state)
        c, s = _cos_sin(x[2])
        u, v = x[3], x[4]
        if self._current is None:
            return c, s, u, v, 0.0, 0.0
        return (c, s) + relative_velocity_terms(c, s, u, v, x[6], x[7])

    def relative_velocity(self, state) -> np.ndarray:
        """nu_r = nu - J(psi)^T [V_cx, V_cy, 0] (nu without a current state)."""
        _, _, u_r, v_r, _, _ = self._relative_velocity_terms(state)
        return vector_of((u_r, v_r, state[..., 5]))

    def _hydrodynamic_force(self, u, v, r, u_r, v_r):
        """-C_RB(nu) nu - C_A(nu_r) nu_r - D(nu_r) nu_r: the vehicle's
        ``diagonal_hydrodynamic_force`` (what the compiled kernels run) with r_r = r (the
        current does not rotate)."""
        return diagonal_hydrodynamic_force(self._hydro, u, v, r, u_r, v_r, r)

    def kernel_constants(self) -> tuple:
        """The model as the compiled kernels take it (``ekf_kernels``' layout): (hydro,
        mass_inverse, thruster_matrix, layout, reversion)."""
        return (self._hydro, self._mass_matrix_inverse, self._thruster_matrix, self._layout,
                self._reversion)

    def project(self, x, P):
        """(x, P) with each loss estimate projected onto [0, 1] and its variance capped at
        ``MAX_LOSS_VARIANCE`` (an unexcited thruster's random walk would otherwise grow far past
        the range; the row and column are scaled, which keeps P positive semi-definite);
        unchanged without the loss states. Called after every prediction and correction. New
        arrays (compiled: ``ekf_kernels.project_into``)."""
        if self.loss is None:
            return x, P
        x, P = np.array(x, dtype=float), np.array(P, dtype=float)
        project = self._kernels.project_into if x.ndim == 1 else self._kernels.project_rows
        project(x, P, self.loss.start, self.num_thrusters, MAX_LOSS_VARIANCE)
        return x, P

    def delivered_thrust(self, state, thrust) -> np.ndarray:
        """(I - K) thrust, N: the thrust with the estimated losses (``thrust`` without them)."""
        if self.loss is None:
            return thrust
        return (1.0 - state[..., self.loss]) * thrust

    def derivatives(self, state, thrust) -> np.ndarray:
        """x_dot = f(x, thrust), shape (n,) (a stack: (N, n)): ``plant_state_derivatives`` with
        the estimated current (zero without the current state) and the estimated losses, plus
        the bias on nu_dot; the augmented states' derivatives are 0 (random walks), the
        current's -mu (V_c - mean) with a reversion rate. Compiled
        (``ekf_kernels.derivatives_into``), constant matrices computed once."""
        return self._of_state_and_thrust(self._kernels.derivatives_into,
                                         self._kernels.derivatives_rows, state, thrust, False)

    def _of_state_and_thrust(self, one, rows, state, thrust, square):
        """Compiled kernel ``one`` of one vehicle's (state, thrust), or ``rows`` of a stack (the
        thrust broadcast to its rows), into an array shaped as the state (``square``: with a
        last axis of the state's size more, a matrix per vehicle)."""
        state = np.asarray(state, dtype=float)
        thrust = np.asarray(thrust, dtype=float)
        out = np.empty(state.shape + (state.shape[-1:] if square else ()))
        if state.ndim == 1:
            one(state, thrust, *self.kernel_constants(), out)
        else:
            rows(state, np.broadcast_to(thrust, state.shape[:-1] + thrust.shape[-1:]),
                 *self.kernel_constants(), out)
        return out

    def model_force(self, state) -> np.ndarray:
        """Every non-thrust body force (N, N, N m) of the model at ``state``:
        hydro(nu, nu_r) + M b (M nu_dot = B (I - K) thrust + this)."""
        _, _, u_r, v_r, _, _ = self._relative_velocity_terms(state)
        x = state if state.ndim == 1 else _components(state)
        force = vector_of(self._hydrodynamic_force(x[3], x[4], x[5], u_r, v_r))
        if self._disturbance is not None:
            force = force + matvec_rows(self._mass_matrix, state[..., self._disturbance])
        return force

    def disturbance_force(self, state) -> np.ndarray:
        """The body force (N, N, N m) the augmented states add to the nominal model at ``state``:
        hydro(nu, nu_r) - hydro(nu, nu) + M b (zeros for the 6-state model). Compiled
        (``ekf_kernels.disturbance_force_into``); a stack (N, n) gives (N, 3)."""
        state = np.asarray(state, dtype=float)
        out = np.empty(state.shape[:-1] + (3,))
        if state.ndim == 1:
            self._kernels.disturbance_force_into(state, self._hydro, self._mass_matrix,
                                                 self._layout, out)
        else:
            self._kernels.disturbance_force_rows(state, self._hydro, self._mass_matrix,
                                                 self._layout, out)
        return out

    def jacobian(self, state, thrust) -> np.ndarray:
        """F = df/dx at (state, thrust), n x n (a stack: (N, n, n)), analytic (the thrust enters
        linearly, so F depends on it only through the loss columns, -M^-1 B diag(thrust)). With
        no current f does not depend on the position (Eq. 1 reads it nowhere): those columns are
        zero; with the current state they stay zero (the current is uniform). The quadratic
        drag's d(|a| a)/da = 2 |a|. Compiled (``ekf_kernels.jacobian_into``).
        """
        return self._of_state_and_thrust(self._kernels.jacobian_into,
                                         self._kernels.jacobian_rows, state, thrust, True)

    def extrapolated_pose(self, x, dt) -> np.ndarray:
        """The pose rows of :func:`extrapolate` (x + dt f(x, thrust))[..., :3], which read no
        thrust: x (n,) with a scalar dt (-> (3,)), or a stack (N, n) with dt (N,) (-> (N, 3));
        where dt <= 0 the pose of x. Compiled (``ekf_kernels.extrapolated_pose_into``)."""
        out = np.empty(x.shape[:-1] + (3,))
        if x.ndim == 1:
            self._kernels.extrapolated_pose_into(x, float(dt), out)
        else:
            self._kernels.extrapolated_pose_rows(x, np.asarray(dt, dtype=float), out)
        return out

    def pose_estimate_of(self, estimate, bookkeeping, t, t_last_column, history_size_column):
        """One vehicle's :meth:`extrapolated_pose` at time t from the filter's discrete-state
        groups (the estimate's leading x, the bookkeeping's t_N and history size columns;
        ``ekf_kernels.pose_estimate_of``)."""
        return self._kernels.pose_estimate_of(estimate, bookkeeping, float(t), t_last_column,
                                              history_size_column)

    def world_velocity_estimate_of(self, estimate, bookkeeping, t, t_last_column,
                                   history_size_column, thrust):
        """One vehicle's :func:`world_velocity` of :func:`extrapolate` at time t from the
        filter's discrete-state groups, as :meth:`pose_estimate_of` reads them, and the thrust
        command (``ekf_kernels.world_velocity_estimate_of``)."""
        return self._kernels.world_velocity_estimate_of(
            estimate, self.state_size, bookkeeping, float(t), t_last_column, history_size_column,
            np.asarray(thrust, dtype=float), *self.kernel_constants())

    def predict(self, x, P, thrust, dt, process_noise_density):
        """:func:`predict` of this model, compiled (``ekf_kernels.predict_into``): one vehicle
        with dt > 0, or a stack with dt (N,) (a row whose dt <= 0 unchanged)."""
        x = np.asarray(x, dtype=float)
        thrust = np.asarray(thrust, dtype=float)
        x_next, P_next = np.empty(x.shape), np.empty(np.shape(P))
        noise = np.asarray(process_noise_density, dtype=float)
        if x.ndim == 1:
            self._kernels.predict_into(x, P, thrust, float(dt), noise, *self.kernel_constants(),
                                       x_next, P_next)
        else:
            self._kernels.predict_rows(
                x, P, np.broadcast_to(thrust, x.shape[:-1] + thrust.shape[-1:]),
                np.broadcast_to(np.asarray(dt, dtype=float), x.shape[:-1]), noise,
                *self.kernel_constants(), x_next, P_next)
        return x_next, P_next


def diagonal_model_refusal(vehicle: VehicleConfig, key: str = "vehicle"):
    """Why the EKF's closed-form model cannot take ``vehicle``, or None: it is written for a
    diagonal mass matrix (centre of gravity at the origin, no off-diagonal added mass)."""
    if vehicle.is_diagonal():
        return None
    return (f"{key}: the EKF's nominal model is written for a diagonal mass matrix (centre of "
            f"gravity at the body origin, no off-diagonal added mass); vehicle {vehicle.name!r} "
            f"has cg_offset {list(vehicle.cg_offset)} and added_mass {vehicle.added_mass}: use "
            "another observer_kind for it")


def predict(model, x, P, thrust, dt, process_noise_density):
    """Propagate (x, P) over dt with the thrust held; returns new (x, P).

    Mean: one classical RK4 step of x_dot = f(x, thrust). Covariance: P <- Phi P Phi^T + Q_c dt,
    Phi = I + A + A^2/2 + A^3/6 + A^4/24 with A = F dt, F = df/dx at the start of the interval: the
    transition matrix of that RK4 step for the linearised model (for a linear model it is exactly
    the RK4 step's matrix, so mean and covariance see the same discretisation). P is symmetrised.
    dt <= 0 returns the inputs unchanged.

    Broadcasts over a leading axis of vehicles (x (N, n), P (N, n, n), thrust (N, k)) with dt a
    scalar or one per vehicle (N,): a vehicle whose dt <= 0 keeps its rows unchanged. A model
    with its own ``predict`` (NominalOdinModel: these steps compiled) is handed the work.
    """
    if np.ndim(dt) == 0:
        if not dt > 0:
            return x, P
    own = getattr(model, "predict", None)
    if own is not None:
        return own(x, P, thrust, dt, process_noise_density)
    if np.ndim(dt) == 0:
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
    P_next = Phi @ P @ transpose_rows(Phi) + process_noise_density * dt_P
    return x_next, 0.5 * (P_next + transpose_rows(P_next))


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
    """eta_dot = J(psi) nu = [c u - s v, s u + c v, r] of a state x (n,) or a stack (N, n)
    (the vehicle's ``kinematics``)."""
    c, s = _cos_sin(x[..., 2])
    return vector_of(kinematics(c, s, x[..., 3], x[..., 4], x[..., 5]))


def update(x, P, z, H, R):
    """Kalman correction with measurement z = H x + v, v ~ N(0, R); returns (x, P, innovation).

    S = H P H^T + R, K = P H^T S^-1, x <- x + K (z - H x), and the Joseph form
    P <- (I - K H) P (I - K H)^T + K R K^T (symmetric and positive semi-definite whatever K's
    rounding), symmetrised. Broadcasts over a leading axis of vehicles (x (N, n), P (N, n, n),
    z (N, m); H and R shared).
    """
    innovation = z - matvec_rows(H, x)
    PHt = P @ H.T
    S = H @ PHt + R
    # P H^T S^-1 (S symmetric)
    K = transpose_rows(np.linalg.solve(transpose_rows(S), transpose_rows(PHt)))
    x_next = x + matvec_rows(K, innovation)
    I_KH = np.eye(x.shape[-1]) - K @ H
    P_next = I_KH @ P @ transpose_rows(I_KH) + K @ R @ transpose_rows(K)
    return x_next, 0.5 * (P_next + transpose_rows(P_next)), innovation


def history_row_layout(n: int, num_thrusters: int | None = None):
    """(row size, x slice, P slice, thrust slice) of a history row [t, prior x (n), prior P
    (n^2, row-major), thrust (k)] of an n-state filter of a k-thruster vehicle (None: the
    default vehicle's; 47 floats for n = 6 and ODIN's 4)."""
    k = default_num_thrusters(num_thrusters)
    return 1 + n + n * n + k, slice(1, 1 + n), slice(1 + n, 1 + n + n * n), \
        slice(1 + n + n * n, 1 + n + n * n + k)


#: Most floats the N vehicles' histories may hold together (2^24, 128 MiB): each update copies
#: the whole history group (Drake's discrete state; the bare block at N = 1000 acoustic_10hz,
#: 100 MB of history, added 402 MB), so the batch's total is what costs. 1342 acoustic_10hz
#: vehicles, 2401 tank_mocap ones.
MAX_BATCH_HISTORY_FLOATS = 2 ** 24


def history_floats(params, num_thrusters: int | None = None) -> int:
    """Floats of one vehicle's history: ``history_capacity()`` rows of 1 + n + n^2 + k (k the
    vehicle's ``num_thrusters``; None: the default vehicle's)."""
    return params.history_capacity() * history_row_layout(params.state_size(num_thrusters),
                                                          num_thrusters)[0]


def max_batch_size(params, num_thrusters: int | None = None) -> int:
    """The most vehicles whose histories fit ``MAX_BATCH_HISTORY_FLOATS`` (validated params;
    ``num_thrusters`` as :func:`history_floats`)."""
    return MAX_BATCH_HISTORY_FLOATS // history_floats(params, num_thrusters)


def projection_of(model):
    """``model.project`` (x, P) -> (x, P) (NominalOdinModel: the losses onto [0, 1]), or the
    identity for a model without one."""
    return getattr(model, "project", None) or (lambda x, P: (x, P))


# -- bookkeeping of the history and the measurement log -------------------------------------


#: Columns of the bookkeeping group: [t_N, position count seen, heading count seen, dropped
#: count, position initialised, heading initialised, history size, log size].
(T_LAST, POSITION_SEEN, HEADING_SEEN, DROPPED, POSITION_INITIALIZED, HEADING_INITIALIZED,
 HISTORY_SIZE, LOG_SIZE) = range(8)
BOOKKEEPING_SIZE = 8
#: Columns of a measurement-log row: [t_m, channel, z0, z1 (0 for the heading), initialises].
LOG_ROW_SIZE = 5
