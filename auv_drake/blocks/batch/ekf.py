"""N extended Kalman filters on the nominal ODIN model in one sampled system."""

import numpy as np
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from auv_drake.blocks.batch import batch_rows, check_batch_size
from auv_drake.blocks.ekf import ExtendedKalmanFilter, ExtendedKalmanFilterConfig
from auv_drake.model.ekf_model import (
    DROPPED,
    HISTORY_SIZE,
    LOG_ROW_SIZE,
    LOG_SIZE,
    NUM_THRUSTERS,
    T_LAST,
    any_accepted,
    bookkeeping_rows,
    cleared_log,
    extrapolate,
    first_kept_row,
    history_row_layout,
    log_fixes,
    predict,
    prune_log,
    refilter,
    replay_starts,
    take_new_fixes,
    world_velocity,
)
from auv_drake.blocks.pose_sensor import MEASUREMENT_INPUTS
from auv_drake.model.vehicle import VehicleConfig

#: Most floats the N vehicles' histories may hold together (2^24, 128 MiB): each update copies
#: the whole history group (Drake's discrete state; the bare block at N = 1000 acoustic_10hz,
#: 100 MB of history, added 402 MB), so the batch's total is what costs. 1342 acoustic_10hz
#: vehicles, 2401 tank_mocap ones.
MAX_BATCH_HISTORY_FLOATS = 2 ** 24


def history_floats(params: ExtendedKalmanFilterConfig) -> int:
    """Floats of one vehicle's history: ``history_capacity()`` rows of 5 + n + n^2."""
    return params.history_capacity() * history_row_layout(params.state_size())[0]


def max_batch_size(params: ExtendedKalmanFilterConfig) -> int:
    """The most vehicles whose histories fit ``MAX_BATCH_HISTORY_FLOATS`` (validated params)."""
    return MAX_BATCH_HISTORY_FLOATS // history_floats(params)


_ESTIMATE, _BOOKKEEPING, _HISTORY, _LOG = range(4)


class BatchExtendedKalmanFilter(LeafSystem):
    """N extended Kalman filters sharing one config and the sensors' timing, not the measurements.

    The filter is ``ExtendedKalmanFilter``'s (see it for the model, Eq. 1 with the augmented
    states, the update order and the state layout): its math (``auv_drake.model.ekf_model``:
    ``predict``, ``update``, ``reset_components``, ``apply_measurement``, ``NominalOdinModel``)
    is called on (N, k) stacks, and so is the bookkeeping the single filter calls with one
    vehicle (``take_new_fixes``, ``prune_log``, ``log_fixes``, ``replay_starts``,
    ``first_kept_row``, ``bookkeeping_rows``); the replay of delayed fixes is ``refilter``
    (``refilter``'s schedule with per-vehicle masks). Each vehicle has its own measurements
    (dropouts and outliers differ): on an update only the vehicles whose count changed correct,
    each replaying from its own start row. Vehicle i's outputs and discrete state equal a single filter's fed vehicle i's
    inputs (tests/test_batch_ekf.py).

    Input ports (vehicles stacked; the pose sensors' outputs):
      position_measurement (2 N), position_time (N), position_count (N): latest delivered
        [x, y] (m, world), when it was taken (s), deliveries so far.
      heading_measurement (N), heading_time (N), heading_count (N): likewise for psi (rad).
      thrust_command (4 N): the commanded thrust T1..T4 per vehicle, N.
      active (N): 1 to run, 0 to hold the vehicle's state (no prediction, no correction) and
        its outputs (no extrapolation).
      (All six measurement ports must be connected, as the single filter's: scenario
      validation requires both channels for the EKF.)

    Output ports (vehicle i's k-vector at [i k, (i + 1) k)):
      pose_estimate (3 N), world_velocity_estimate (3 N): extrapolated to the context time
        (state, time, thrust_command, active).
      covariance_diagonal (6 N), dropped_measurement_count (N), model_force_estimate (3 N);
      current_estimate (2 N, estimate_current), disturbance_estimate (3 N,
      estimate_disturbance), disturbance_force_estimate (3 N, either), effectiveness_estimate
      (4 N, estimate_thruster_loss): from state, as the single filter's.

    Discrete state: the single filter's four groups, vehicles stacked (vehicle i's block equals
    a single filter's group): estimate (N (n + n^2)), bookkeeping (8 N), history (N capacity
    (5 + n + n^2)), measurement log (N 2 capacity 5). The history's rows have the same times
    for every running vehicle (they update together). Its size is each vehicle's single bound
    (``validation.check_history_rows``, in ``params.validate``) and, for the batch, at most
    ``MAX_BATCH_HISTORY_FLOATS`` floats in total (``max_batch_size`` vehicles; a scenario batch
    larger than that is refused by ``simulation.batch.check_batch`` before any block is built).
    """

    def __init__(self, vehicle: VehicleConfig | None, params: ExtendedKalmanFilterConfig | None,
                 batch_size: int, model=None):
        super().__init__()
        self.batch_size = N = check_batch_size(batch_size)
        self.filter = ExtendedKalmanFilter(vehicle, params, model)  # the equations and constants
        params = self.params = self.filter.params
        self.model = self.filter.model
        n = self._n = self.filter._n
        self._capacity = self.filter._capacity
        self._row_size = self.filter._row_size
        if N > max_batch_size(params):
            raise ValueError(
                f"BatchExtendedKalmanFilter: {N} vehicles' histories of {self._capacity} rows "
                f"(ekf.history_length {params.history_length:g} s / prediction_period "
                f"{params.prediction_period:g} s) of {self._row_size} floats are "
                f"{N * history_floats(params)} floats, more than {MAX_BATCH_HISTORY_FLOATS} "
                f"(at most {max_batch_size(params)} vehicles): use a smaller batch or a shorter "
                "history_length")
        for name, size in MEASUREMENT_INPUTS.items():
            setattr(self, f"{name}_input_port", self.DeclareVectorInputPort(name, size * N))
        self.thrust_command_input_port = self.DeclareVectorInputPort("thrust_command", 4 * N)
        self.active_input_port = self.DeclareVectorInputPort("active", N)

        single_context = self.filter.CreateDefaultContext()
        for group in range(4):
            self.DeclareDiscreteState(BasicVector(np.tile(
                single_context.get_discrete_state(group).get_value(), N)))
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=params.prediction_period, offset_sec=0.0, update=self._update)

        extrapolation = {self.xd_ticket(), self.time_ticket(),
                         self.thrust_command_input_port.ticket(),
                         self.active_input_port.ticket()}
        from_state = {self.xd_ticket()}
        self._loss = self.filter._loss
        self._disturbance = None
        if params.estimate_disturbance:
            start = n - 3 - (0 if self._loss is None else NUM_THRUSTERS)
            self._disturbance = slice(start, start + 3)
        outputs = [("pose_estimate", 3, self._calc_pose_estimate, extrapolation),
                   ("world_velocity_estimate", 3, self._calc_world_velocity_estimate,
                    extrapolation),
                   ("covariance_diagonal", 6, self._calc_covariance_diagonal, from_state),
                   ("dropped_measurement_count", 1, self._calc_dropped_measurement_count,
                    from_state)]
        if hasattr(self.model, "model_force"):
            outputs.append(("model_force_estimate", 3, self._calc_model_force_estimate,
                            from_state))
        if params.estimate_current:
            outputs.append(("current_estimate", 2, self._calc_current_estimate, from_state))
        if params.estimate_disturbance:
            outputs.append(("disturbance_estimate", 3, self._calc_disturbance_estimate,
                            from_state))
        if params.estimate_current or params.estimate_disturbance:
            outputs.append(("disturbance_force_estimate", 3,
                            self._calc_disturbance_force_estimate, from_state))
        if params.estimate_thruster_loss:
            outputs.append(("effectiveness_estimate", NUM_THRUSTERS,
                            self._calc_effectiveness_estimate, from_state))
        for name, size, calc, prerequisites in outputs:
            setattr(self, f"{name}_output_port", self.DeclareVectorOutputPort(
                name, size * N, calc, prerequisites_of_calc=prerequisites))

    # -- state access -------------------------------------------------------
    def _group(self, context, group) -> np.ndarray:
        """Discrete state group ``group`` as a read-only (N, k) view (no copy)."""
        return batch_rows(context.get_discrete_state(group).get_value(), self.batch_size)

    def estimate(self, context):
        """(x (N, n), P (N, n, n)) of the last update, copies."""
        value = self._group(context, _ESTIMATE)
        n = self._n
        return value[:, :n].copy(), value[:, n:].reshape(-1, n, n).copy()

    # -- the update -----------------------------------------------------------
    def _update(self, context, discrete_state):
        N, n, capacity = self.batch_size, self._n, self._capacity
        params, filt = self.params, self.filter
        t = context.get_time()
        running = np.flatnonzero(self.active_input_port.Eval(context) > 0.5)
        if len(running) == 0:
            return EventStatus.Succeeded()  # every vehicle holds (the state is pre-copied)
        estimate = self._group(context, _ESTIMATE)[running]
        x = estimate[:, :n]
        P = estimate[:, n:].reshape(-1, n, n)
        bookkeeping = self._group(context, _BOOKKEEPING)[running]
        # The running vehicles have updated together since the start: one time and history size.
        t_last, history_size = bookkeeping[0, T_LAST], int(bookkeeping[0, HISTORY_SIZE])
        # The history is shifted in place in discrete_state (Drake pre-initialises it with the
        # current values): the largest group, copied as few times as possible.
        rows = slice(None) if len(running) == N else running
        stored = self._group(context, _HISTORY).reshape(N, capacity, self._row_size)
        history = discrete_state.get_mutable_vector(_HISTORY).get_mutable_value().reshape(
            N, capacity, self._row_size)
        log = np.array(self._group(context, _LOG)[running]).reshape(
            len(running), 2 * capacity, LOG_ROW_SIZE)
        log_size = bookkeeping[:, LOG_SIZE].astype(int)

        def inputs(name):
            return batch_rows(getattr(self, f"{name}_input_port").Eval(context), N)[running]

        thrust = inputs("thrust_command")

        # 1-2. Predict to t (not before the first update), store the prior, prune the history.
        if history_size:
            x, P = filt._project(*predict(self.model, x, P, thrust, t - t_last,
                                          filt._process_noise_density))
        times = np.append(stored[running[0], :history_size, 0], t)
        first_kept = first_kept_row(times, t, params.history_length, params.prediction_period,
                                    capacity)
        size = len(times) - first_kept
        if first_kept:
            history[rows, :size - 1] = stored[rows, first_kept:history_size]
        history[rows, size - 1] = np.concatenate(
            [np.full((len(running), 1), t), x, P.reshape(len(running), -1), thrust], axis=1)
        if size < history_size:
            history[rows, size:history_size] = 0.0
        times = times[first_kept:]
        t_oldest = times[0]

        # 3. New measurements per vehicle (a changed count), dropped if older than the history;
        # the log pruned to the history's window, the accepted fixes logged in time order.
        fixes = take_new_fixes(
            bookkeeping, (inputs("position_count")[:, 0], inputs("heading_count")[:, 0]),
            (inputs("position_time")[:, 0], inputs("heading_time")[:, 0]),
            t, t_oldest, params.initialize_from_first_measurement)
        log, log_size = prune_log(log, log_size, t_oldest)
        correcting = np.flatnonzero(any_accepted(fixes))
        if len(correcting):
            log, log_size = log_fixes(log, log_size, fixes, lambda channel: inputs(
                ("position_measurement", "heading_measurement")[channel]))
            starts = replay_starts(times, fixes)[correcting]
            first = int(starts.min())  # only the rows a replay reads or rewrites
            vehicles = running[correcting]
            replayed = history[vehicles, first:size]
            x, P = x.copy(), P.copy()
            x[correcting], P[correcting] = refilter(
                self.model, replayed, starts - first, log[correcting], log_size[correcting],
                filt._process_noise_density, filt._noise_covariances)
            history[vehicles, first:size] = replayed

        # Write back (the frozen vehicles' rows as they were; the history is written above).
        for group, value in ((_ESTIMATE, np.concatenate([x, P.reshape(len(running), -1)],
                                                        axis=1)),
                             (_BOOKKEEPING, bookkeeping_rows(t, fixes, size, log_size)),
                             (_LOG, cleared_log(log, log_size).reshape(len(running), -1))):
            if len(running) == N:
                discrete_state.set_value(group, value.ravel())
            else:
                full = np.array(self._group(context, group))
                full[running] = value
                discrete_state.set_value(group, full.ravel())
        return EventStatus.Succeeded()

    # -- outputs --------------------------------------------------------------
    def extrapolated_state(self, context) -> np.ndarray:
        """(N, n): each running vehicle's x_N + (t - t_N) f(x_N, T_cmd(t)); a frozen vehicle's
        x_N."""
        x = self._group(context, _ESTIMATE)[:, :self._n]
        bookkeeping = self._group(context, _BOOKKEEPING)
        running = (self.active_input_port.Eval(context) > 0.5) & (
            bookkeeping[:, HISTORY_SIZE] > 0)
        dt = np.where(running, context.get_time() - bookkeeping[:, T_LAST], 0.0)
        return extrapolate(self.model, x, dt, batch_rows(
            self.thrust_command_input_port.Eval(context), self.batch_size))

    def _calc_pose_estimate(self, context, output):
        output.SetFromVector(self.extrapolated_state(context)[:, :3].ravel())

    def _calc_world_velocity_estimate(self, context, output):
        output.SetFromVector(world_velocity(self.extrapolated_state(context)).ravel())

    def _calc_covariance_diagonal(self, context, output):
        n = self._n
        P = self._group(context, _ESTIMATE)[:, n:].reshape(-1, n, n)
        output.SetFromVector(np.diagonal(P, axis1=1, axis2=2)[:, :6].ravel())

    def _calc_dropped_measurement_count(self, context, output):
        output.SetFromVector(self._group(context, _BOOKKEEPING)[:, DROPPED].copy())

    def _state_estimate(self, context):
        return self._group(context, _ESTIMATE)[:, :self._n]

    def _calc_current_estimate(self, context, output):
        output.SetFromVector(self._state_estimate(context)[:, 6:8].ravel())

    def _calc_disturbance_estimate(self, context, output):
        output.SetFromVector(self._state_estimate(context)[:, self._disturbance].ravel())

    def _calc_effectiveness_estimate(self, context, output):
        output.SetFromVector(self._state_estimate(context)[:, self._loss].ravel())

    def _calc_model_force_estimate(self, context, output):
        output.SetFromVector(self.model.model_force(self._state_estimate(context)).ravel())

    def _calc_disturbance_force_estimate(self, context, output):
        output.SetFromVector(
            self.model.disturbance_force(self._state_estimate(context)).ravel())


def connect_batch_ekf(builder, ekf: BatchExtendedKalmanFilter, sensors, thrust_port,
                      active_port) -> None:
    """Wire ``ekf``'s inputs as ``build_closed_loop`` wires the single filter's: each of the six
    measurement inputs from the one of ``sensors`` (systems, e.g. the batch position and heading
    sensors) that has an output port of that name, ``thrust_command`` from ``thrust_port`` (the
    thrust the observer is told: the allocation's ``thrust_command``, or with thruster dynamics
    their ``thrust``; 4 N), ``active`` from ``active_port`` (the monitor's, N). ValueError
    naming a measurement port that no sensor has (the single filter needs all six)."""
    for name in MEASUREMENT_INPUTS:
        sources = [sensor for sensor in sensors if sensor.HasOutputPort(name)]
        if len(sources) != 1:
            raise ValueError(f"connect_batch_ekf: {len(sources)} of the sensors have an output "
                             f"port {name!r}; the EKF needs exactly one")
        builder.Connect(sources[0].GetOutputPort(name), ekf.GetInputPort(name))
    builder.Connect(thrust_port, ekf.GetInputPort("thrust_command"))
    builder.Connect(active_port, ekf.GetInputPort("active"))
