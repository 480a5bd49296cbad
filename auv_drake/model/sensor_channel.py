"""The math of a sampled measurement channel (``blocks.pose_sensor``'s ``SampledPoseChannel``):
its clock, latency buffer and random draws, for one vehicle or N.

Random draws. Samples come in blocks of ``SAMPLES_PER_DRAW`` (k // SAMPLES_PER_DRAW), each block
from its own generator ``seeding.seeded_generator(seed, stream, block)``, which draws, for every
sample of the block at once: the dropout uniforms, the outlier uniforms, the noise normals (one per
component) and the outlier normals (one per component). So every draw is a pure function of
(seed, stream, k): the same seed gives the same measurements bit for bit, samples can be drawn in
any order, and changing a probability does not shift the noise of other samples. (One generator
per block rather than per sample: building a generator costs far more than a draw.)

One copy of the math. ``ChannelModel`` holds a channel's timing, draws (``draw_block``,
``ChannelModel.sample_errors``) and buffer update (``ChannelModel.advance``), for one vehicle
(``SampledPoseChannel`` of one vehicle: per-vehicle values are scalars, the buffer
(capacity, 1 + m), so its update stays scalar work) or for N on arrays with a leading axis of
vehicles (``SampledPoseChannel`` of N vehicles); small helpers (``_column``, ``_shifted``, ...,
and ``model.rows``' ``any_vehicle``, ``where_vehicle``) give both the same per-vehicle result.
"""

import copy
import math
from typing import NamedTuple, Optional, Sequence

import numpy as np

from auv_drake.model.rows import any_vehicle, where_vehicle
from auv_drake.model.validation import check_config

#: Samples whose random numbers one generator draws (see "Random draws" above).
SAMPLES_PER_DRAW = 256

#: Relative tolerance (in sample periods) for deciding that an event time is a sample or a
#: delivery time, and for treating a latency as a whole number of periods.
_TIME_TOLERANCE = 1e-6


def _component_array(values, num_components) -> np.ndarray:
    if len(values) == 0:
        return np.zeros(num_components)
    return np.asarray(values, dtype=float)


def draw_block(generator: np.random.Generator, num_components: int):
    """The random numbers of one block of ``SAMPLES_PER_DRAW`` samples from ``generator`` (seeded
    by ``(seed, stream, block)``), in this order: dropout uniforms (S,), outlier uniforms (S,),
    noise normals (S, m), outlier normals (S, m)."""
    count = SAMPLES_PER_DRAW
    return (generator.random(count), generator.random(count),
            generator.standard_normal((count, num_components)),
            generator.standard_normal((count, num_components)))


class ChannelState(NamedTuple):
    """A channel's discrete state for N vehicles: measurement (N, m), time (N,), count (N,)
    floats; pending (N, capacity, 1 + m) rows [k, value] oldest first (zero beyond num_pending);
    num_pending (N,) and next_sample (N,) int. For one vehicle (``SampledPoseChannel``) the same
    without the vehicle axis: measurement (m,), time and count floats, pending (capacity, 1 + m),
    num_pending and next_sample ints."""
    measurement: np.ndarray
    time: np.ndarray
    count: np.ndarray
    pending: np.ndarray
    num_pending: np.ndarray
    next_sample: np.ndarray


class ChannelModel:
    """The timing, draws and buffer of one channel (``SampledPoseChannel``'s math), on arrays
    with a leading axis of N vehicles sharing the configuration (a ``SampledPoseChannel`` of N
    vehicles calls the same methods with N > 1).

    ``config`` (a ``MeasurementChannelConfig``) is validated and copied; ``channel`` names it in
    errors; ``components`` are the measured indices into [x, y, psi].
    """

    def __init__(self, config, channel: str, components: Sequence[int]):
        components = tuple(int(index) for index in components)
        if not components or any(index not in (0, 1, 2) for index in components):
            raise ValueError(f"components must be indices into [x, y, psi], got {components!r}")
        num_components = len(components)
        check_config(config, num_components, channel)
        self.config = copy.deepcopy(config)
        self.channel = channel
        self.components = components
        # The measured components as a slice when contiguous (a view: cheaper than a list).
        self.component_list = (slice(components[0], components[-1] + 1)
                               if components == tuple(range(components[0], components[-1] + 1))
                               else list(components))
        self.num_components = num_components
        self.period = float(config.sample_period)
        self.latency = float(config.latency)
        self.noise_std = _component_array(config.noise_std, num_components)
        self.bias = _component_array(config.bias, num_components)
        self.outlier_std = _component_array(config.outlier_std, num_components)
        self.dropout_probability = config.dropout_probability
        self.outlier_probability = config.outlier_probability
        self.tolerance = _TIME_TOLERANCE * self.period
        # A channel with no random part skips its generators (their construction dominates).
        self.is_random = bool(np.any(self.noise_std) or config.dropout_probability > 0.0
                              or (config.outlier_probability > 0.0
                                  and np.any(self.outlier_std)))
        periods = self.latency / self.period
        whole_periods = round(periods)
        # A latency within the tolerance of whole periods delivers at the sample times.
        self.delivers_at_sample_times = abs(periods - whole_periods) < _TIME_TOLERANCE
        self.delivery_offset = (None if self.delivers_at_sample_times
                                else self.latency - math.floor(periods) * self.period)
        self.capacity = max(1, int(math.ceil(periods - _TIME_TOLERANCE)))
        self.row_width = 1 + num_components
        self._slots = np.arange(self.capacity)

    def sample_errors(self, dropout_uniforms, outlier_uniforms, noises, outlier_normals):
        """(dropped, outlier, error) of samples from their random numbers (``draw_block``'s,
        any leading shape; the normals with a last axis of m): dropped and outlier bool,
        error = bias + noise_std noise (+ outlier_std outlier normal for an outlier)."""
        outlier = np.asarray(outlier_uniforms < self.outlier_probability)
        error = self.bias + self.noise_std * noises
        error = np.where(outlier[..., None], error + self.outlier_std * outlier_normals, error)
        return np.asarray(dropout_uniforms < self.dropout_probability), outlier, error

    def _due(self, k, t):
        """Whether sample(s) k (taken at k T) are due for delivery at t."""
        return k * self.period + self.latency <= t + self.tolerance

    def _num_due(self, pending, num_pending, t):
        """The number of due samples at the head of each buffer: k T + L is non-decreasing in k
        and the rows are oldest first, so the due ones lead (rows beyond num_pending are not
        samples)."""
        if isinstance(num_pending, np.ndarray):
            return ((self._slots < num_pending[:, None])
                    & self._due(pending[:, :, 0], t)).sum(axis=1)
        num_due = 0  # one vehicle: a scalar loop (numpy's masked sum costs about 20 us here)
        while num_due < num_pending and self._due(pending[num_due, 0], t):
            num_due += 1
        return num_due

    def advance(self, t: float, state: ChannelState, read_pose, draw,
                running: Optional[np.ndarray] = None) -> ChannelState:
        """The state after the update at time ``t``: deliver the due pending samples, oldest
        first (the newest of them is the output), then take sample k if t is its sample time and
        it has not been taken yet (delivered at once if due, else buffered). ``read_pose()``
        gives the pose ((3,) for one vehicle, (N, 3) for N), ``draw(k)`` the (dropped, error) of
        sample k (bool and (m,), or (N,) and (N, m)); both are called only when needed.
        ``running`` (N,) bool: the vehicles whose buffer overflow raises (all by default; the
        others' results are to be discarded). A group that does not change is returned as the
        same object (``state``'s own)."""
        pending, num_pending, next_sample = state.pending, state.num_pending, state.next_sample
        measurement, time, count = state.measurement, state.time, state.count
        capacity = pending.shape[-2]
        if any_vehicle(num_pending):
            num_due = self._num_due(pending, num_pending, t)
            if any_vehicle(num_due):
                delivered = num_due > 0
                row = _last_due_row(pending, num_due)
                measurement = where_vehicle(_column(delivered), row[..., 1:], measurement)
                time = where_vehicle(delivered, row[..., 0] * self.period, time)
                pending = _shifted(pending, num_due)
                num_pending = num_pending - num_due
                count = count + num_due
        k = int(round(t / self.period))
        if abs(t - k * self.period) <= self.tolerance:
            take = next_sample <= k
            if any_vehicle(take):
                next_sample = where_vehicle(take, k + 1, next_sample)
                dropped, error = draw(k)
                keep = where_vehicle(dropped, False, take)
                if any_vehicle(keep):
                    value = read_pose()[..., self.component_list] + error
                    if self._due(k, t):
                        measurement = where_vehicle(_column(keep), value, measurement)
                        time = where_vehicle(keep, k * self.period, time)
                        count = count + keep
                    else:
                        full = keep & (num_pending >= capacity)
                        if running is not None:
                            full = full & running
                        if any_vehicle(full):
                            raise RuntimeError(f"{self.channel}: pending-sample buffer overflow "
                                               f"at t = {t} (capacity {capacity})")
                        pending = _appended(pending, num_pending, keep, k, value,
                                            copy=pending is state.pending)
                        num_pending = num_pending + keep
        return ChannelState(measurement, time, count, pending, num_pending, next_sample)

    def initialize(self, t: float, state: ChannelState, read_pose, draw) -> ChannelState:
        """The initialization update: ``advance`` (sample 0), then, until the first delivery
        (count 0), the exact pose as the held measurement (where the vehicle was launched is
        known)."""
        state = self.advance(t, state, read_pose, draw)
        undelivered = state.count == 0.0
        if not any_vehicle(undelivered):
            return state
        exact = read_pose()[..., self.component_list]
        return state._replace(
            measurement=where_vehicle(_column(undelivered), exact, state.measurement))


# -- one vehicle or N ------------------------------------------------------------------------
# ChannelModel's per-vehicle values are scalars for one vehicle (Python bool, int, float: the
# single channel's update stays scalar work) and arrays (N,) for N; these helpers (and
# model.rows' any_vehicle, where_vehicle) give both the same per-vehicle result.

def _column(values):
    """Per-vehicle values (N,) as a column (N, 1), to select rows of (N, m); a scalar as is."""
    return values[:, None] if isinstance(values, np.ndarray) else values


def _last_due_row(pending, num_due):
    """Each vehicle's buffer row num_due - 1 (row 0 for a vehicle with none due, not to be used):
    pending (capacity, w) and an int >= 1, or (N, capacity, w) and (N,)."""
    if isinstance(num_due, np.ndarray):
        return pending[np.arange(len(num_due)), np.maximum(num_due - 1, 0)]
    return pending[num_due - 1]


def _shifted(pending: np.ndarray, num_due) -> np.ndarray:
    """Each vehicle's buffer with its first num_due rows removed, zeros filling the end."""
    capacity, width = pending.shape[-2:]
    if isinstance(num_due, np.ndarray) and not (num_due == num_due[0]).all():
        source = np.arange(capacity)[None, :] + num_due[:, None]
        return np.where((source < capacity)[:, :, None], np.take_along_axis(
            pending, np.minimum(source, capacity - 1)[:, :, None], axis=1), 0.0)
    shift = int(num_due[0]) if isinstance(num_due, np.ndarray) else int(num_due)
    if shift == capacity:
        return np.zeros(pending.shape)
    return np.concatenate([pending[..., shift:, :],
                           np.zeros(pending.shape[:-2] + (shift, width))], axis=-2)


def _appended(pending: np.ndarray, num_pending, keep, k: int, value, copy: bool) -> np.ndarray:
    """The buffers with the row [k, value] (value (m,) or (N, m)) appended after the num_pending
    rows of the vehicles that ``keep`` (which have room): a copy if ``copy``, else ``pending``
    itself, written."""
    if copy:
        pending = pending.copy()
    if isinstance(keep, np.ndarray):
        index = np.flatnonzero(keep)
        slot = np.minimum(num_pending[index], pending.shape[1] - 1)
        pending[index, slot, 0] = k
        pending[index, slot, 1:] = value[index]
    else:
        pending[num_pending, 0] = k
        pending[num_pending, 1:] = value
    return pending
