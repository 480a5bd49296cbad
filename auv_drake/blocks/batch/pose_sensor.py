"""N vehicles' pose measurement channel (position or heading) in one sampled system."""

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem

from auv_drake.blocks.batch import batch_rows, check_batch_size
from auv_drake.blocks.pose_sensor import (
    HEADING_CHANNEL_STREAM,
    HEADING_COMPONENTS,
    POSITION_CHANNEL_STREAM,
    POSITION_COMPONENTS,
    SAMPLES_PER_DRAW,
    ChannelModel,
    ChannelState,
    MeasurementChannelConfig,
    draw_block,
)
from auv_drake.model.seeding import seeded_generators
from auv_drake.model.validation import MAX_SEED, check_integer

#: Blocks of ``SAMPLES_PER_DRAW`` samples drawn at once for every vehicle (the window the channel
#: keeps: 4,096 samples, 41 s at 100 Hz; N = 200 position channels hold about 20 MB of draws).
DRAW_WINDOW_BLOCKS = 16


class BatchSampledPoseChannel(LeafSystem):
    """N ``SampledPoseChannel``s sharing one configuration, each vehicle with its own seed.

    The timing, draws and buffer are ``ChannelModel``'s (``advance``, ``initialize``,
    ``sample_errors``), the single channel's own, on (N, ...) arrays; vehicle i's outputs are bit
    for bit those of ``SampledPoseChannel(config, channel, components, seeds[i], stream)`` fed
    vehicle i's pose. Events: the single channel's (``ChannelModel.declare_events``).

    Draws: one block of ``SAMPLES_PER_DRAW`` samples per (vehicle, block) from its ``(seed,
    stream, block)`` generator (``seeding.seeded_generators``: the N x B generators seeded
    vectorised; the draws loop over them in Python once per window, not per step), turned into
    dropouts and errors in one ``sample_errors`` call. The channel keeps a window of
    ``DRAW_WINDOW_BLOCKS`` blocks from the block of the sample it needs (samples are taken in
    time order) and draws the next window when a sample falls past it: memory does not grow
    with the duration.

    Input ports: pose (3 N): [x, y, psi] per vehicle (m, m, rad); active (N): 1 to run, 0 to
    hold every state of the vehicle (frozen).
    Output ports (discrete state, no feedthrough), vehicle i's entries at [i m, (i + 1) m) and i:
      ``<channel>_measurement`` (m N), ``<channel>_time`` (N, s), ``<channel>_count`` (N).
    Discrete state groups: the three outputs; pending (N x capacity x (1 + m), vehicle-major:
    the single channel's buffer per vehicle); bookkeeping (2 N: per vehicle the number of pending
    samples and the index of the next sample to take).
    """

    def __init__(self, config: MeasurementChannelConfig, channel: str, components, seeds,
                 stream: int):
        super().__init__()
        seeds = [check_integer(f"{channel} sensor seeds[{i}]", seed, 0, MAX_SEED)
                 for i, seed in enumerate(seeds)]
        self.batch_size = N = check_batch_size(len(seeds))
        self.model = model = ChannelModel(config, channel, components)
        self.channel, self.seeds, self.stream = channel, np.array(seeds, dtype=np.int64), stream
        self.capacity = model.capacity
        m = model.num_components
        self.pose_input_port = self.DeclareVectorInputPort("pose", 3 * N)
        self.active_input_port = self.DeclareVectorInputPort("active", N)
        self._indices = {
            "measurement": self.DeclareDiscreteState(np.zeros(m * N)),
            "time": self.DeclareDiscreteState(np.zeros(N)),
            "count": self.DeclareDiscreteState(np.zeros(N)),
            "pending": self.DeclareDiscreteState(np.zeros(N * self.capacity * model.row_width)),
            "bookkeeping": self.DeclareDiscreteState(np.zeros(2 * N)),
        }
        for what in ("measurement", "time", "count"):
            setattr(self, f"{what}_output_port", self.DeclareStateOutputPort(
                f"{channel}_{what}", self._indices[what]))
        # The drawn window: samples [first, first + width) (a cache of the pure draws).
        self._first_sample = 0
        self._dropped = np.zeros((N, 0), dtype=bool)
        self._error = np.zeros((N, 0, m))
        model.declare_events(self, self._initialize, self._update)

    def _draw_window(self, first_block: int):
        """Draw blocks [first_block, first_block + DRAW_WINDOW_BLOCKS) of every vehicle into the
        window, replacing it."""
        N, m = self.batch_size, self.model.num_components
        blocks = np.arange(first_block, first_block + DRAW_WINDOW_BLOCKS)
        entropy = np.stack([np.repeat(self.seeds, len(blocks)), np.full(N * len(blocks),
                            self.stream), np.tile(blocks, N)], axis=1)
        draws = [draw_block(generator, m) for generator in seeded_generators(entropy)]
        shape = (N, len(blocks) * SAMPLES_PER_DRAW)
        self._dropped, _, self._error = self.model.sample_errors(
            *(np.concatenate([draw[part] for draw in draws]).reshape(shape + (m,) * (part > 1))
              for part in range(4)))
        self._first_sample = first_block * SAMPLES_PER_DRAW

    def _draw(self, k: int):
        """(dropped (N,), error (N, m)) of sample k: ``SampledPoseChannel.sample`` per vehicle."""
        if not self.model.is_random:
            return (np.zeros(self.batch_size, dtype=bool),
                    np.tile(self.model.bias, (self.batch_size, 1)))
        offset = k - self._first_sample
        if not 0 <= offset < self._dropped.shape[1]:
            self._draw_window(k // SAMPLES_PER_DRAW)
            offset = k - self._first_sample
        return self._dropped[:, offset], self._error[:, offset]

    def _state(self, context) -> ChannelState:
        N = self.batch_size
        value = lambda name: context.get_discrete_state(self._indices[name]).get_value()  # noqa
        bookkeeping = batch_rows(value("bookkeeping"), N).astype(int)
        return ChannelState(
            measurement=batch_rows(value("measurement"), N), time=value("time").copy(),
            count=value("count").copy(),
            pending=value("pending").reshape(N, self.capacity, self.model.row_width),
            num_pending=bookkeeping[:, 0], next_sample=bookkeeping[:, 1])

    def _write(self, context, old: ChannelState, new: ChannelState, discrete_state):
        active = self.active_input_port.Eval(context) > 0.5
        if not active.all():
            new = ChannelState(*(np.where(active.reshape((-1,) + (1,) * (a.ndim - 1)), a, b)
                                 for a, b in zip(new, old)))
        for name in ("measurement", "time", "count", "pending"):
            discrete_state.set_value(self._indices[name], getattr(new, name).reshape(-1))
        discrete_state.set_value(self._indices["bookkeeping"], np.stack(
            [new.num_pending, new.next_sample], axis=1).astype(float).reshape(-1))
        return EventStatus.Succeeded()

    def _read_pose(self, context):
        return lambda: batch_rows(self.pose_input_port.Eval(context), self.batch_size)

    def _running(self, context):
        return self.active_input_port.Eval(context) > 0.5

    def _initialize(self, context, discrete_state):
        old = self._state(context)
        return self._write(context, old, self.model.initialize(
            context.get_time(), old, self._read_pose(context), self._draw), discrete_state)

    def _update(self, context, discrete_state):
        old = self._state(context)
        return self._write(context, old, self.model.advance(
            context.get_time(), old, self._read_pose(context), self._draw,
            running=self._running(context)), discrete_state)


class BatchPositionSensor(BatchSampledPoseChannel):
    """N position channels (``PositionSensor``): ports ``"pose"`` (3 N), ``"active"`` (N) in,
    ``"position_measurement"`` (2 N), ``"position_time"`` (N), ``"position_count"`` (N) out."""

    def __init__(self, config: MeasurementChannelConfig, seeds):
        super().__init__(config, "position", POSITION_COMPONENTS, seeds, POSITION_CHANNEL_STREAM)


class BatchHeadingSensor(BatchSampledPoseChannel):
    """N heading channels (``HeadingSensor``): ports ``"pose"`` (3 N), ``"active"`` (N) in,
    ``"heading_measurement"`` (N), ``"heading_time"`` (N), ``"heading_count"`` (N) out."""

    def __init__(self, config: MeasurementChannelConfig, seeds):
        super().__init__(config, "heading", HEADING_COMPONENTS, seeds, HEADING_CHANNEL_STREAM)
