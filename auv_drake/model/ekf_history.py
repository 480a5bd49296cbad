"""The extended Kalman filter's update: the history and measurement-log bookkeeping and the
replay of delayed fixes (:func:`update_filters`), compiled, for one vehicle or a stack.

The Drake block ``auv_drake.blocks.ekf.ExtendedKalmanFilter`` holds the filter as four
discrete-state groups (estimate, bookkeeping, history, log; its docstring gives the layout and
the update order) and hands them to :func:`update_filters` whole: one call per update, a loop
over the running vehicles inside it, each vehicle's update on its own rows. The prediction,
correction and loss projection it runs are ``auv_drake.model.ekf_kernels``' compiled
``predict_into``, ``correct_into`` and ``project_into`` with the nominal model's constants.

A model without compiled kernels (the tests' linear one) runs the very same functions as
Python: :func:`python_update_filters` rebinds them to ``ekf_model.predict`` (the model's own
``predict`` where it has one) and the model's ``project`` (if any), so the bookkeeping has one
source.

The kernels are compiled by numba on first use and cached on disk; they inline
``ekf_kernels``' functions, the vehicle's closed forms and ``ekf_model``'s constants, so the
cache is dropped when any of those files changes (``ekf_kernels.drop_stale_kernels``).
"""

import math
import types

import numpy as np

from auv_drake.model import ekf_kernels, ekf_model, vehicle as vehicle_model
from auv_drake.model.ekf_kernels import correct_into, drop_stale_kernels, predict_into, \
    project_into
from auv_drake.model.ekf_model import (
    DROPPED, HEADING_CHANNEL, HISTORY_SIZE, LOG_ROW_SIZE, LOG_SIZE, MAX_LOSS_VARIANCE,
    POSITION_CHANNEL, POSITION_INITIALIZED, POSITION_SEEN, T_LAST, predict, projection_of)

#: Every kernel compiled here, in definition order (dropped together when stale).
KERNELS = []


def _compiled(function):
    kernel = ekf_kernels.compile_kernel(function)
    KERNELS.append(kernel)
    return kernel


#: Layout of ``update_filters``' ``settings``: [history_length (s), prediction_period (s),
#: initialise from the first measurement (1 or 0)].
HISTORY_LENGTH, PREDICTION_PERIOD, INITIALIZE = range(3)
#: The channels' measurement widths, by channel number.
_WIDTHS = (2, 1)
#: ``update_filters``' outcomes: every vehicle updated; a vehicle's measurement log full (more
#: than two fixes an update within the history: updates not advancing in time); a vehicle's
#: groups not a filter's (a history or log size outside its group, a log row of no channel).
UPDATED, LOG_FULL, BAD_STATE = range(3)


# -- the nominal model's prediction and projection (rebound for a model in Python) ------------

@_compiled
def _model_predict(x, P, thrust, dt, noise_density, model, x_out, P_out):
    """(x_out, P_out) = the prediction over dt > 0 (``ekf_kernels.predict_into``; ``model`` the
    nominal model's constants: hydro, mass_inverse, thruster_matrix, layout, reversion)."""
    predict_into(x, P, thrust, dt, noise_density, model[0], model[1], model[2], model[3],
                 model[4], x_out, P_out)


@_compiled
def _model_project(x, P, model):
    """In place: the loss estimates onto [0, 1] with capped variance (``project_into``), where
    the model has loss states."""
    loss = model[3][2]
    if loss >= 0:
        project_into(x, P, loss, model[2].shape[1], MAX_LOSS_VARIANCE)


def _python_predict(x, P, thrust, dt, noise_density, model, x_out, P_out):
    x_out[:], P_out[:] = predict(model, x, P, thrust, dt, noise_density)


def _python_project(x, P, model):
    x[:], P[:] = projection_of(model)(x, P)


# -- one vehicle's steps ------------------------------------------------------------------------
# (Loops rather than reshape and array assignment: numba's carry an error path whose
# compilation costs seconds.)

@_compiled
def _copy(source, target):
    """In place: target (k,) = source (k,)."""
    for i in range(source.shape[0]):
        target[i] = source[i]


@_compiled
def _copy_rows(source, target):
    """In place: target (rows, k) = source (rows, k)."""
    for i in range(source.shape[0]):
        for j in range(source.shape[1]):
            target[i, j] = source[i, j]


@_compiled
def _read_matrix(flat, P):
    """In place: P (n, n) = the row-major ``flat`` (n^2,)."""
    n = P.shape[0]
    for i in range(n):
        for j in range(n):
            P[i, j] = flat[i * n + j]


@_compiled
def _write_matrix(P, flat):
    """In place: ``flat`` (n^2,) = P (n, n), row-major."""
    n = P.shape[0]
    for i in range(n):
        for j in range(n):
            flat[i * n + j] = P[i, j]


@_compiled
def _predicted(x, P, thrust, dt, noise_density, model):
    """In place: (x, P) predicted over dt (unchanged for dt <= 0), then projected."""
    if dt > 0.0:
        x_next, P_next = np.empty(x.shape), np.empty(P.shape)
        _model_predict(x, P, thrust, dt, noise_density, model, x_next, P_next)
        _copy(x_next, x)
        _copy_rows(P_next, P)
    _model_project(x, P, model)


@_compiled
def _measured(x, P, entry, position_covariance, heading_covariance, model):
    """In place: (x, P) corrected by the log row ``entry`` [t_m, channel, z0, z1, initialises]
    (the Joseph-form correction, ``correct_into``), or its components initialised from it (x =
    z, their covariance R, uncorrelated with the rest); then projected."""
    channel = int(entry[1])
    width = _WIDTHS[channel]
    R = position_covariance if channel == POSITION_CHANNEL else heading_covariance
    first = 0 if channel == POSITION_CHANNEL else 2  # the state index measured first
    if entry[4] != 0.0:
        for a in range(width):
            x[first + a] = entry[2 + a]
            P[first + a, :] = 0.0
            P[:, first + a] = 0.0
        for a in range(width):
            for b in range(width):
                P[first + a, first + b] = R[a, b]
    else:
        indices = np.arange(first, first + width)
        x_next, P_next = np.empty(x.shape), np.empty(P.shape)
        correct_into(x, P, indices, entry[2:2 + width].copy(), R, x_next, P_next)
        _copy(x_next, x)
        _copy_rows(P_next, P)
    _model_project(x, P, model)


@_compiled
def _refilter(history, size, start, log, log_size, noise_density, position_covariance,
              heading_covariance, model, x, P):
    """Re-run the filter from history row ``start`` to row ``size - 1`` through the logged
    measurements; (x, P) in place become the posterior at the last row's time.

    ``history`` rows [t, prior x, prior P, thrust] in time order: the prior (before that time's
    corrections) at t, and the thrust held over the interval that led to t; ``log`` rows [t_m,
    channel, z0, z1, initialises] in time order, the first ``log_size`` valid. Each measurement
    taken at or after the start row's time is applied at its own time t_m: predict to t_m with
    the thrust of the interval containing it, correct (or initialise), predict on. Rows start +
    1 ... size - 1 are overwritten with the new priors; every prediction and correction is
    projected."""
    n = x.shape[0]
    _copy(history[start, 1:1 + n], x)
    _read_matrix(history[start, 1 + n:1 + n + n * n], P)
    thrust_start = 1 + n + n * n
    pointer = 0  # the first logged measurement at or after the start row's time
    while pointer < log_size and log[pointer, 0] < history[start, 0]:
        pointer += 1
    for row in range(start, size):
        t_current = history[row, 0]
        t_next = history[row + 1, 0] if row + 1 < size else math.inf
        while pointer < log_size and log[pointer, 0] < t_next:  # the interval's measurements
            if row + 1 < size:
                t_m = max(log[pointer, 0], t_current)
                _predicted(x, P, history[row + 1, thrust_start:], t_m - t_current,
                           noise_density, model)
                t_current = t_m
            _measured(x, P, log[pointer], position_covariance, heading_covariance, model)
            pointer += 1
        if row + 1 >= size:
            break
        _predicted(x, P, history[row + 1, thrust_start:], t_next - t_current, noise_density,
                   model)
        _copy(x, history[row + 1, 1:1 + n])
        _write_matrix(P, history[row + 1, 1 + n:thrust_start])


@_compiled
def _sort_log(log, log_size):
    """The first ``log_size`` rows of ``log`` sorted by time, then channel, in place (an
    insertion sort: stable, of equal keys the older entry first; the log is nearly sorted)."""
    for i in range(1, log_size):
        j = i
        while j > 0 and (log[j - 1, 0] > log[j, 0]
                         or (log[j - 1, 0] == log[j, 0] and log[j - 1, 1] > log[j, 1])):
            for column in range(LOG_ROW_SIZE):
                log[j - 1, column], log[j, column] = log[j, column], log[j - 1, column]
            j -= 1


@_compiled
def _update_vehicle(t, stored, history, estimate_in, estimate, bookkeeping_in, bookkeeping,
                    log_in, log, thrust, counts, times, measurements, settings, noise_density,
                    position_covariance, heading_covariance, model):
    """One vehicle's update at t: reads its groups as they were (``stored`` history,
    ``estimate_in``, ``bookkeeping_in``, ``log_in``) and writes the new ones (``history``,
    pre-set to the stored rows; ``estimate``, ``bookkeeping``, ``log``). ``counts``, ``times``,
    ``measurements``: pairs (position, heading) of the channels' inputs. Returns UPDATED, or
    LOG_FULL / BAD_STATE with the groups part-written (no write outside them)."""
    n = noise_density.shape[0]
    capacity = history.shape[0]
    if not (0.0 <= bookkeeping_in[HISTORY_SIZE] <= capacity
            and 0.0 <= bookkeeping_in[LOG_SIZE] <= log.shape[0]):
        return BAD_STATE
    for row in range(int(bookkeeping_in[LOG_SIZE])):
        if log_in[row, 1] != POSITION_CHANNEL and log_in[row, 1] != HEADING_CHANNEL:
            return BAD_STATE
    t_last = bookkeeping_in[T_LAST]
    history_size = int(bookkeeping_in[HISTORY_SIZE])

    # 1. The history's window at t: the rows within history_length of t (a margin of 1e-9
    # prediction_period for rounding), at most capacity of them, t's own last.
    t_oldest_kept = t - settings[HISTORY_LENGTH] - 1e-9 * settings[PREDICTION_PERIOD]
    first_kept = 0
    while first_kept < history_size and stored[first_kept, 0] < t_oldest_kept:
        first_kept += 1
    first_kept = max(history_size + 1 - capacity, first_kept)
    size = history_size + 1 - first_kept
    if first_kept:
        _copy_rows(stored[first_kept:history_size], history[:size - 1])
    history[size:history_size] = 0.0
    history[size - 1, 0] = t
    t_oldest = history[0, 0]

    # 2. New measurements: a channel whose count changed has a new fix (only the newest of
    # several is seen), taken at min(time, t); one older than the history (or untimed: NaN) is
    # dropped and counted, the others accepted. A channel's first accepted fix initialises its
    # pose components if so configured. The log loses its rows older than the history and gains
    # the accepted fixes, in time order.
    dropped = bookkeeping_in[DROPPED]
    stale = 0
    log_size = int(bookkeeping_in[LOG_SIZE])
    while stale < log_size and log_in[stale, 0] < t_oldest:
        stale += 1
    log_size -= stale
    _copy_rows(log_in[stale:stale + log_size], log[:log_size])
    t_first = math.inf  # the oldest accepted fix's time
    for channel in (POSITION_CHANNEL, HEADING_CHANNEL):
        was_seen = bookkeeping_in[POSITION_SEEN + channel]
        was_initialized = bookkeeping_in[POSITION_INITIALIZED + channel]
        new = counts[channel] != was_seen
        t_m = min(times[channel], t)
        too_old = new and not t_m >= t_oldest
        accepted = new and not too_old
        bookkeeping[POSITION_SEEN + channel] = counts[channel] if new else was_seen
        bookkeeping[POSITION_INITIALIZED + channel] = 1.0 if accepted else was_initialized
        if too_old:
            dropped += 1.0
        if accepted:
            if log_size >= log.shape[0]:
                return LOG_FULL
            log[log_size, 0] = t_m
            log[log_size, 1] = channel
            log[log_size, 2] = measurements[channel][0]
            log[log_size, 3] = measurements[channel][1] if _WIDTHS[channel] > 1 else 0.0
            log[log_size, 4] = 1.0 if (was_initialized == 0.0
                                       and settings[INITIALIZE] != 0.0) else 0.0
            log_size += 1
            t_first = min(t_first, t_m)
    log[log_size:] = 0.0
    replays = t_first < math.inf
    if replays:
        _sort_log(log, log_size)
    # The replay's start: the newest history row at or before the oldest accepted fix.
    start = size - 1
    for row in range(size - 1):
        if history[row + 1, 0] > t_first:
            start = row
            break

    # 3. The prior at t, stored with the thrust held since the last update: predicted (not at
    # the first update: the initial estimate is valid then) unless a replay from an earlier row
    # rewrites it.
    x = estimate_in[:n].copy()
    P = np.empty((n, n))
    _read_matrix(estimate_in[n:], P)
    if history_size > 0 and not (replays and start < size - 1):
        _predicted(x, P, thrust, t - t_last, noise_density, model)
    _copy(x, history[size - 1, 1:1 + n])
    _write_matrix(P, history[size - 1, 1 + n:1 + n + n * n])
    _copy(thrust, history[size - 1, 1 + n + n * n:])

    # 4. The replay.
    if replays:
        _refilter(history, size, start, log, log_size, noise_density, position_covariance,
                  heading_covariance, model, x, P)
    _copy(x, estimate[:n])
    _write_matrix(P, estimate[n:])
    bookkeeping[T_LAST] = t
    bookkeeping[DROPPED] = dropped
    bookkeeping[HISTORY_SIZE] = size
    bookkeeping[LOG_SIZE] = log_size
    return UPDATED


@_compiled
def update_filters(vehicles, t, stored, history, estimate_in, estimate, bookkeeping_in,
                   bookkeeping, log_in, log, thrust, position_count, heading_count,
                   position_time, heading_time, position, heading, settings, noise_density,
                   position_covariance, heading_covariance, model):
    """The update at t of the filters ``vehicles`` (indices into the stacks' leading axis; the
    others' groups are left as they are). Per vehicle: ``stored`` / ``history`` (capacity, 1 + n
    + n^2 + k), ``estimate_in`` / ``estimate`` (n + n^2), ``bookkeeping_in`` / ``bookkeeping``
    (8), ``log_in`` / ``log`` (2 capacity, 5), the group as it was and the group to write (the
    written ones pre-set to the old values: Drake's discrete update); the inputs ``thrust``
    (k), ``position_count``, ``heading_count``, ``position_time``, ``heading_time`` (1),
    ``position`` (2), ``heading`` (1). ``settings``: [history_length, prediction_period,
    initialise from first measurement]; the process noise density (n, n) and the channels' R;
    ``model`` the nominal model's constants (see :func:`_model_predict`). Returns (-1, UPDATED),
    or (vehicle, outcome) for the first vehicle not updated (:data:`LOG_FULL`,
    :data:`BAD_STATE`; the written groups then part-written, to be discarded)."""
    for vehicle in vehicles:
        outcome = _update_vehicle(
            t, stored[vehicle], history[vehicle], estimate_in[vehicle], estimate[vehicle],
            bookkeeping_in[vehicle], bookkeeping[vehicle], log_in[vehicle], log[vehicle],
            thrust[vehicle], (position_count[vehicle, 0], heading_count[vehicle, 0]),
            (position_time[vehicle, 0], heading_time[vehicle, 0]),
            (position[vehicle], heading[vehicle]), settings, noise_density, position_covariance,
            heading_covariance, model)
        if outcome != UPDATED:
            return vehicle, outcome
    return -1, UPDATED


def python_update_filters(model):
    """:func:`update_filters` as Python for a model without compiled kernels (any object with
    ``derivatives(x, u)`` and ``jacobian(x, u)``, optionally ``predict`` and ``project``): the
    same functions' code, with the model's prediction (``ekf_model.predict``) and projection
    in place of the compiled ones; ``model`` is then passed as the model argument."""
    namespace = dict(globals(), _model_predict=_python_predict, _model_project=_python_project)
    for kernel in (_predicted, _measured, _refilter, _update_vehicle, update_filters):
        function = kernel.py_func
        namespace[function.__name__] = types.FunctionType(
            function.__code__, namespace, function.__name__, function.__defaults__)
    return namespace["update_filters"]


drop_stale_kernels(KERNELS, (vehicle_model.__file__, ekf_kernels.__file__, ekf_model.__file__),
                   "ekf_history.source-stamp")
