"""The math of a sampled measurement channel (``blocks.pose_sensor``'s ``SampledPoseChannel``):
its clock, latency and random draws, for one vehicle or N.

Random draws. Samples come in blocks of ``SAMPLES_PER_DRAW`` (k // SAMPLES_PER_DRAW), each block
from its own generator ``seeding.seeded_generator(seed, stream, block)``, which draws, for every
sample of the block at once: the dropout uniforms, the outlier uniforms, the noise normals (one per
component) and the outlier normals (one per component). So every draw is a pure function of
(seed, stream, k): the same seed gives the same measurements bit for bit, samples can be drawn in
any order, and changing a probability does not shift the noise of other samples. (One generator
per block rather than per sample: building a generator costs far more than a draw.)

One copy of the math. ``ChannelModel`` holds a channel's timing and draws (``draw_block``,
``ChannelModel.sample_errors``), for one vehicle or N vehicles sharing the configuration; the
buffer's update is ``auv_drake.model.channel_update``'s compiled ``advance_channels``, one call
for one vehicle or N.
"""

import copy
import math
from typing import Sequence

import numpy as np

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


class ChannelModel:
    """The timing and draws of one channel (``SampledPoseChannel``'s), for one vehicle or N
    sharing the configuration (the buffer's update: ``channel_update.advance_channels``).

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

    def sample_errors(self, dropout_uniforms, outlier_uniforms, noises, outlier_normals):
        """(dropped, outlier, error) of samples from their random numbers (``draw_block``'s,
        any leading shape; the normals with a last axis of m): dropped and outlier bool,
        error = bias + noise_std noise (+ outlier_std outlier normal for an outlier)."""
        outlier = np.asarray(outlier_uniforms < self.outlier_probability)
        error = self.bias + self.noise_std * noises
        error = np.where(outlier[..., None], error + self.outlier_std * outlier_normals, error)
        return np.asarray(dropout_uniforms < self.dropout_probability), outlier, error

    def is_due(self, k: int, t: float) -> bool:
        """Whether sample k (taken at k T) is due for delivery at t."""
        return k * self.period + self.latency <= t + self.tolerance

    def sample_at(self, t: float) -> int:
        """The index k of the sample taken at t (k T = t within the tolerance), or -1 where t is
        not a sample time."""
        k = int(round(t / self.period))
        return k if abs(t - k * self.period) <= self.tolerance else -1
