"""Pose sensors a real vehicle has: position (x, y) and heading (psi) on separate channels.

Each channel has its own clock (``sample_period``), a pure delay (``latency``, any non-negative
real: whole or fractional sample periods), Gaussian noise, a constant bias, random dropouts and
random outliers (a gross error of a configurable size), and every delivered measurement carries
the time at which it was taken. The ports follow the measurement interface shared with the
estimators: ``"<channel>_measurement"``, ``"<channel>_time"``, ``"<channel>_count"``.

Timing. Sample k is taken at ``t_k = k * sample_period`` (k >= 0, including t = 0) and, unless it
is dropped, delivered at ``t_k + latency``. Both happen in discrete updates: an initialization
update (sample 0), a periodic update at the sample times (offset 0) and, when the latency is not a
whole number of periods, a periodic update at the delivery times (offset ``latency mod period``).
Samples taken but not yet delivered wait in a buffer in discrete state.

Random draws: ``auv_drake.model.sensor_channel`` (``ChannelModel``); the buffer's update:
``auv_drake.model.channel_update`` (compiled, one copy for one vehicle or N).
"""

# No `from __future__ import annotations`: yaml_load_typed needs real type hints on the configs.
import dataclasses
from typing import List, NamedTuple, Optional, Sequence, Tuple

import numpy as np
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem
from pydrake.systems.primitives import Demultiplexer, Multiplexer, Selector, SelectorParams

from auv_drake.blocks.stacked import check_batch_size
from auv_drake.model.seeding import seeded_generator, seeded_generators
from auv_drake.model.sensor_channel import SAMPLES_PER_DRAW, ChannelModel, draw_block
from auv_drake.model.validation import MAX_PERIOD, MAX_SEED, MAX_TIME, MIN_PERIOD, check_bool, \
    check_config, check_integer, check_number

#: SeedSequence stream numbers (velocity_sensor.py uses 101-103).
POSITION_CHANNEL_STREAM = 111
HEADING_CHANNEL_STREAM = 112

#: Blocks of ``SAMPLES_PER_DRAW`` samples N vehicles' channel draws at once for every vehicle
#: (the window it keeps: 4,096 samples, 41 s at 100 Hz; N = 200 position channels hold about
#: 20 MB of draws).
DRAW_WINDOW_BLOCKS = 16

#: The pose components each channel measures (indices into the plant's [x, y, psi]).
POSITION_COMPONENTS = (0, 1)
HEADING_COMPONENTS = (2,)

#: Largest noise standard deviation, bias or outlier size of a channel, m or rad: far beyond any
#: sensor (an acoustic fix is centimetres to metres), below the overflow that 1e308 causes.
MAX_MEASUREMENT_ERROR = 1e4


def _check_components(name, values, num_components, minimum=None):
    """A per-component list: empty (zero on every component) or exactly num_components long,
    each entry within +-MAX_MEASUREMENT_ERROR."""
    if not isinstance(values, (list, tuple)):
        raise ValueError(f"{name} must be a list, got {values!r}")
    if len(values) not in (0, num_components):
        raise ValueError(f"{name} must have {num_components} entries (or none: all zero), got "
                         f"{len(values)}: {values!r}")
    for index, value in enumerate(values):
        check_number(f"{name}[{index}]", value, minimum, ceiling=MAX_MEASUREMENT_ERROR,
                     floor=-MAX_MEASUREMENT_ERROR)


@dataclasses.dataclass
class MeasurementChannelConfig:
    """One measurement channel (position or heading): clock, delay, noise, bias, dropouts and
    outliers (``SampledPoseChannel``).

    A sample k taken at ``t_k = k * sample_period`` reads ``pose(t_k) + bias + noise_k`` (plus a
    gross error ``N(0, outlier_std^2)`` if it is an outlier) and is delivered at
    ``t_k + latency`` unless it is dropped. Per-component lists (``noise_std``, ``bias``,
    ``outlier_std``) have one entry per measured component (position: x, y; heading: psi) or are
    empty, meaning zero on every component.
    """

    # Build this channel. False: the channel is absent (the exact pose component is used).
    enabled: bool = False
    # Time between samples, s (> 0). Sample k is taken at k * sample_period.
    sample_period: float = 0.01
    # Pure delay from taking a sample to delivering it, s (>= 0, <= max_latency): any real,
    # whole or fractional sample periods.
    latency: float = 0.0
    # The largest latency this channel accepts, s (>= 0): a guard against a mistyped unit.
    max_latency: float = 5.0
    # Standard deviation of the Gaussian noise per component (m for position, rad for heading;
    # >= 0).
    noise_std: List[float] = dataclasses.field(default_factory=list)
    # Constant bias added to every sample, per component (m for position, rad for heading).
    bias: List[float] = dataclasses.field(default_factory=list)
    # Probability that a sample is lost (never delivered), in [0, 1).
    dropout_probability: float = 0.0
    # Probability that a sample is an outlier (carries a gross error), in [0, 1].
    outlier_probability: float = 0.0
    # Standard deviation of an outlier's gross error per component (m or rad; >= 0), added on
    # top of the noise.
    outlier_std: List[float] = dataclasses.field(default_factory=list)

    def validate(self, num_components: int, key: str = "channel"):
        """Raises ValueError naming the field (``<key>.<field>``) if a value is out of range."""
        name = key
        check_bool(f"{name}.enabled", self.enabled)
        check_number(f"{name}.sample_period", self.sample_period, 0, strict=True,
                     floor=MIN_PERIOD, ceiling=MAX_PERIOD)
        check_number(f"{name}.max_latency", self.max_latency, 0, ceiling=MAX_TIME)
        check_number(f"{name}.latency", self.latency, 0)
        if not self.latency <= self.max_latency:
            raise ValueError(f"{name}.latency must be <= max_latency ({self.max_latency}), got "
                             f"{self.latency!r}")
        _check_components(f"{name}.noise_std", self.noise_std, num_components, 0.0)
        _check_components(f"{name}.bias", self.bias, num_components)
        check_number(f"{name}.dropout_probability", self.dropout_probability, 0,
                     maximum=1, strict_maximum=True)
        check_number(f"{name}.outlier_probability", self.outlier_probability, 0, maximum=1)
        _check_components(f"{name}.outlier_std", self.outlier_std, num_components, 0.0)


def _default_position_channel():
    return MeasurementChannelConfig(noise_std=[0.0, 0.0], bias=[0.0, 0.0], outlier_std=[0.0, 0.0])


def _default_heading_channel():
    return MeasurementChannelConfig(noise_std=[0.0], bias=[0.0], outlier_std=[0.0])


@dataclasses.dataclass
class PoseSensorsConfig:
    """The vehicle's pose sensors: a position channel (x, y; m, world frame) and a heading channel
    (psi; rad, never wrapped), each configured independently. Both off by default (the paper's
    exact, continuous pose)."""

    # Position fix [x, y] (e.g. motion capture, LBL/USBL acoustic positioning).
    position: MeasurementChannelConfig = dataclasses.field(
        default_factory=_default_position_channel)
    # Heading [psi] (e.g. a compass or a fibre-optic gyro compass).
    heading: MeasurementChannelConfig = dataclasses.field(
        default_factory=_default_heading_channel)

    def validate(self, key: Optional[str] = None):
        """Raises ValueError naming the field; ``key`` prefixes the channel names."""
        prefix = "" if not key else f"{key}."
        self.position.validate(len(POSITION_COMPONENTS), f"{prefix}position")
        self.heading.validate(len(HEADING_COMPONENTS), f"{prefix}heading")


class ChannelSample(NamedTuple):
    """The random part of one sample: whether it is dropped, whether it is an outlier, and the
    error added to the true pose components (bias + noise + outlier error)."""
    dropped: bool
    outlier: bool
    error: np.ndarray


class SampledPoseChannel(LeafSystem):
    """One pose measurement channel: sampled, delayed, noisy, biased, with dropouts and outliers,
    for N >= 1 vehicles sharing the configuration, each with its own seed.

    Sample k, taken at ``t_k = k * sample_period``, is
    ``pose[components](t_k) + bias + noise_k (+ outlier error)`` and is delivered at
    ``t_k + latency`` unless dropped.

    Vehicles. ``seed`` is one seed (N = 1) or a list of one per vehicle (N = its length); ports
    and state groups are the N vehicles' vectors stacked (``auv_drake.blocks.stacked``; sizes
    below per vehicle). Vehicle i's outputs are bit for bit those of a channel of its own with
    ``seeds[i]`` fed vehicle i's pose.

    Input ports: ``"pose"`` (3): ``[x, y, psi]`` (m, m, rad), world frame, from the plant;
    ``"active"`` (1 per vehicle, only when N > 1): 1 to run, 0 to hold every state of the vehicle
    (frozen).
    Output ports (all from discrete state: no direct feedthrough):
      ``"<channel>_measurement"`` (m = len(components)): the latest delivered measurement (m for
          position, rad for heading; before the first delivery the exact pose at the start, noise
          free: where the vehicle was launched is known).
      ``"<channel>_time"`` (1): the time t_k (s) at which that measurement was taken (0 before the
          first delivery).
      ``"<channel>_count"`` (1): the number of measurements delivered so far (+1 per delivery; a
          dropped sample never moves it).

    State (discrete): the three output groups above; ``pending`` (capacity x (1 + m), row-major:
    sample index k and value of each sample taken but not yet delivered, oldest first, capacity
    ``max(1, ceil(latency / sample_period))``; vehicle-major for N); ``bookkeeping`` (2: number of
    pending samples, index of the next sample to take).

    Events: an initialization update (the sample at the start time, if it is on the sample grid),
    a periodic update every ``sample_period`` at offset 0 (take a sample; with a latency of zero
    or whole periods, also deliver the due one, oldest first, in the same update) and, if the
    latency is not a whole number of periods, a periodic update every ``sample_period`` at offset
    ``latency mod sample_period`` (deliver). A measurement delivered at t is read by other
    systems' updates at t from the pre-update state (Drake), i.e. at their next update.

    Draws. One vehicle caches the block of the sample it needs. N vehicles draw a window of
    ``DRAW_WINDOW_BLOCKS`` blocks per vehicle at once from the ``(seed, stream, block)``
    generators (``seeding.seeded_generators``, seeded vectorised), from the block of the sample
    needed (samples are taken in time order), and the next window when a sample falls past it:
    memory does not grow with the duration.

    Parameters: a ``MeasurementChannelConfig`` (validated, copied; ``enabled`` is not read), the
    channel name, the measured pose ``components``, the scenario ``seed`` (or seeds) and the
    SeedSequence ``stream`` of this channel. The timing and draws are ``ChannelModel``'s
    (``model``); each update is one call of ``channel_update.advance_channels`` on the state
    groups, for one vehicle or N.
    """

    def __init__(self, config: MeasurementChannelConfig, channel: str,
                 components: Sequence[int], seed=0, stream: int = POSITION_CHANNEL_STREAM):
        super().__init__()
        if isinstance(seed, (list, tuple, np.ndarray)):
            seeds = [check_integer(f"{channel} sensor seeds[{i}]", value, 0, MAX_SEED)
                     for i, value in enumerate(seed)]
        else:
            seeds = [int(seed)]
        self.batch_size = N = check_batch_size(len(seeds))
        self.model = model = ChannelModel(config, channel, components)
        self.config = model.config
        self.channel = channel
        self.components = model.components
        self.seed = seeds[0]
        self.seeds = np.array(seeds, dtype=np.int64)
        self.stream = int(stream)
        self.capacity = model.capacity
        self._cached_block = None
        num_components = model.num_components

        self.pose_input_port = self.DeclareVectorInputPort("pose", 3 * N)
        self.active_input_port = self.DeclareVectorInputPort("active", N) if N > 1 else None
        self._measurement_index = self.DeclareDiscreteState(
            BasicVector(np.zeros(num_components * N)))
        self._time_index = self.DeclareDiscreteState(BasicVector(np.zeros(N)))
        self._count_index = self.DeclareDiscreteState(BasicVector(np.zeros(N)))
        self._pending_index = self.DeclareDiscreteState(
            BasicVector(np.zeros(N * self.capacity * model.row_width)))
        self._bookkeeping_index = self.DeclareDiscreteState(BasicVector(np.zeros(2 * N)))
        self.measurement_output_port = self.DeclareStateOutputPort(
            f"{channel}_measurement", self._measurement_index)
        self.time_output_port = self.DeclareStateOutputPort(f"{channel}_time", self._time_index)
        self.count_output_port = self.DeclareStateOutputPort(f"{channel}_count", self._count_index)
        # N vehicles' drawn window: samples [first, first + width) (a cache of the pure draws).
        self._first_sample = 0
        self._dropped = np.zeros((N, 0), dtype=bool)
        self._error = np.zeros((N, 0, num_components))
        if N > 1:  # the (N, ...) form of the draws, chosen once
            self._draw = self._draw_rows
        self._no_draw = (np.zeros(N, dtype=bool), np.tile(model.bias, (N, 1)))
        self._components = np.array(model.components, dtype=np.int64)
        self._one_vehicle = np.zeros(1, dtype=np.int64)
        # The update's kernel (imported here, not at the top: a run without sensors does not
        # load the compiler), loaded now for the arrays the update passes, on no vehicle.
        from auv_drake.model.channel_update import advance_channels
        self._advance_channels = advance_channels
        self._call_advance(np.zeros(0, dtype=np.int64), 0.0, 0, np.zeros((N, 3)),
                           *self._no_draw, np.zeros((N, num_components)), np.zeros(N),
                           np.zeros(N), np.zeros((N, self.capacity, model.row_width)),
                           np.zeros((N, 2)))
        # The initialization update, the updates at the sample times and, for a fractional
        # latency, at the delivery times (module doc, "Timing").
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=model.period, offset_sec=0.0, update=self._update)
        if model.delivery_offset is not None:
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=model.period, offset_sec=model.delivery_offset, update=self._update)

    def get_pose_input_port(self):
        return self.pose_input_port

    def get_measurement_output_port(self):
        return self.measurement_output_port

    def get_time_output_port(self):
        return self.time_output_port

    def get_count_output_port(self):
        return self.count_output_port

    def _draw_block(self, block: int):
        """(dropped, outlier, error) arrays of samples block * SAMPLES_PER_DRAW ...:
        ``sample_errors`` of the block's ``draw_block`` (cached: the last block). One vehicle."""
        if self._cached_block is None or self._cached_block[0] != block:
            self._cached_block = (block,) + self.model.sample_errors(*draw_block(
                seeded_generator(self.seed, self.stream, block), self.model.num_components))
        return self._cached_block[1:]

    def _draw_window(self, first_block: int):
        """Draw blocks [first_block, first_block + DRAW_WINDOW_BLOCKS) of every vehicle into the
        window, replacing it (N vehicles)."""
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
        """(dropped (1,), error (1, m)) of sample k: views of the cached block, not to be
        written. One vehicle."""
        if not self.model.is_random:
            return self._no_draw
        dropped, _, error = self._draw_block(k // SAMPLES_PER_DRAW)
        i = k % SAMPLES_PER_DRAW
        return dropped[i:i + 1], error[i:i + 1]

    def _draw_rows(self, k: int):
        """(dropped (N,), error (N, m)) of sample k, N vehicles (from the window)."""
        if not self.model.is_random:
            return self._no_draw
        offset = k - self._first_sample
        if not 0 <= offset < self._dropped.shape[1]:
            self._draw_window(k // SAMPLES_PER_DRAW)
            offset = k - self._first_sample
        return (np.ascontiguousarray(self._dropped[:, offset]),
                np.ascontiguousarray(self._error[:, offset]))

    def sample(self, k: int, vehicle: int = 0) -> ChannelSample:
        """The random part of vehicle ``vehicle``'s sample k: a pure function of (seed, stream,
        k)."""
        check_integer("vehicle", vehicle, 0, self.batch_size - 1)
        if not self.model.is_random:
            return ChannelSample(dropped=False, outlier=False, error=self.model.bias.copy())
        if vehicle == 0:
            dropped, outlier, error = self._draw_block(k // SAMPLES_PER_DRAW)
        else:
            dropped, outlier, error = self.model.sample_errors(*draw_block(seeded_generator(
                int(self.seeds[vehicle]), self.stream, k // SAMPLES_PER_DRAW),
                self.model.num_components))
        i = k % SAMPLES_PER_DRAW
        return ChannelSample(dropped=bool(dropped[i]), outlier=bool(outlier[i]),
                             error=error[i].copy())

    def _call_advance(self, vehicles, t, sample, pose, dropped, error, *groups):
        """``advance_channels`` at t for ``vehicles`` with this channel's timing: sample index
        ``sample`` (-1: none) and its draws, the pose (N, 3) and the state ``groups``
        (measurement, time, count, pending, bookkeeping, shaped as it takes them); returns the
        vehicle it refused, or -1."""
        model = self.model
        return self._advance_channels(
            vehicles, t, model.period, model.latency, model.tolerance, sample,
            sample >= 0 and model.is_due(sample, t), pose, self._components, dropped, error,
            *groups)

    def _advance(self, context, discrete_state, initializing: bool = False):
        """The update at the context's time: ``advance_channels`` on the running vehicles'
        groups, in place in ``discrete_state`` (which Drake pre-sets to the old values: a frozen
        vehicle's are left so); ``initializing``: then, until the first delivery (count 0), the
        exact pose as the held measurement (where the vehicle was launched is known)."""
        N, model = self.batch_size, self.model
        t = context.get_time()
        sample = model.sample_at(t)
        dropped, error = self._no_draw if sample < 0 else self._draw(sample)
        vehicles = (self._one_vehicle if N == 1 else
                    np.flatnonzero(self.active_input_port.Eval(context) > 0.5))
        pose = self.pose_input_port.Eval(context).reshape(N, 3)
        group = discrete_state.get_mutable_value
        measurement = group(self._measurement_index).reshape(N, model.num_components)
        count = group(self._count_index)
        bookkeeping = group(self._bookkeeping_index).reshape(N, 2)
        refused = self._call_advance(
            vehicles, t, sample, pose, dropped, error, measurement, group(self._time_index),
            count, group(self._pending_index).reshape(N, self.capacity, model.row_width),
            bookkeeping)
        if refused >= 0:
            which = f" (vehicle {refused})" if N > 1 else ""
            from auv_drake.model.channel_update import NUM_PENDING
            num_pending = bookkeeping[refused, NUM_PENDING]  # unwritten: as it was
            if not 0.0 <= num_pending <= self.capacity:
                raise RuntimeError(f"{self.channel}: discrete state at t = {t}{which} has "
                                   f"{num_pending:g} pending samples, expected 0 to "
                                   f"{self.capacity}")
            raise RuntimeError(f"{self.channel}: pending-sample buffer overflow at t = {t}{which} "
                               f"(capacity {self.capacity})")
        if initializing:
            for vehicle in vehicles:
                if count[vehicle] == 0.0:
                    measurement[vehicle] = pose[vehicle, self._components]
        return EventStatus.Succeeded()

    def _initialize(self, context, discrete_state):
        """Sample 0; until the first delivery the held measurement is the exact initial pose."""
        return self._advance(context, discrete_state, initializing=True)

    def _update(self, context, discrete_state):
        return self._advance(context, discrete_state)


class PositionSensor(SampledPoseChannel):
    """The position channel: measures ``[x, y]`` (m, world frame); ports ``"pose"`` (3) in,
    ``"position_measurement"`` (2), ``"position_time"`` (1), ``"position_count"`` (1) out, per
    vehicle (``seed``: one, or a list of one per vehicle). See ``SampledPoseChannel`` for state,
    timing and draws (stream ``POSITION_CHANNEL_STREAM``)."""

    def __init__(self, config: MeasurementChannelConfig, seed=0):
        super().__init__(config, "position", POSITION_COMPONENTS, seed, POSITION_CHANNEL_STREAM)


class HeadingSensor(SampledPoseChannel):
    """The heading channel: measures ``[psi]`` (rad, never wrapped); ports ``"pose"`` (3) in,
    ``"heading_measurement"`` (1), ``"heading_time"`` (1), ``"heading_count"`` (1) out, per
    vehicle (``seed``: one, or a list of one per vehicle). See ``SampledPoseChannel`` for state,
    timing and draws (stream ``HEADING_CHANNEL_STREAM``)."""

    def __init__(self, config: MeasurementChannelConfig, seed=0):
        super().__init__(config, "heading", HEADING_COMPONENTS, seed, HEADING_CHANNEL_STREAM)


#: The measurement inputs every sampled estimator declares: name -> size (the channels' outputs).
MEASUREMENT_INPUTS = {f"{channel}_{what}": (len(components) if what == "measurement" else 1)
                      for channel, components in (("position", POSITION_COMPONENTS),
                                                  ("heading", HEADING_COMPONENTS))
                      for what in ("measurement", "time", "count")}


def declare_measurement_input_ports(system) -> None:
    """Declare the six measurement inputs of ``MEASUREMENT_INPUTS`` on ``system`` (a LeafSystem
    being constructed), each kept on it as ``<name>_input_port``."""
    for name, size in MEASUREMENT_INPUTS.items():
        setattr(system, f"{name}_input_port", system.DeclareVectorInputPort(name, size))


def declare_estimate_output_ports(system, calc_pose_estimate, calc_world_velocity_estimate,
                                  prerequisites) -> None:
    """Declare a sampled estimator's "pose_estimate" (3) and "world_velocity_estimate" (3)
    outputs, both extrapolated to the context time from ``prerequisites`` (their tickets), kept on
    ``system`` as ``<name>_output_port``."""
    system.pose_estimate_output_port = system.DeclareVectorOutputPort(
        "pose_estimate", 3, calc_pose_estimate, prerequisites_of_calc=prerequisites)
    system.world_velocity_estimate_output_port = system.DeclareVectorOutputPort(
        "world_velocity_estimate", 3, calc_world_velocity_estimate,
        prerequisites_of_calc=prerequisites)


def add_pose_sensors(builder, pose_port, config: PoseSensorsConfig, seed: int = 0
                     ) -> Tuple[Optional[PositionSensor], Optional[HeadingSensor]]:
    """Adds the enabled channels of ``config`` to ``builder`` (named ``"position_sensor"`` and
    ``"heading_sensor"``), each reading the plant's ``pose_port`` (3). Returns
    ``(position_sensor, heading_sensor)``, ``None`` for a disabled channel."""
    check_config(config)
    position_sensor = heading_sensor = None
    if config.position.enabled:
        position_sensor = builder.AddNamedSystem(
            "position_sensor", PositionSensor(config.position, seed=seed))
        builder.Connect(pose_port, position_sensor.get_pose_input_port())
    if config.heading.enabled:
        heading_sensor = builder.AddNamedSystem(
            "heading_sensor", HeadingSensor(config.heading, seed=seed))
        builder.Connect(pose_port, heading_sensor.get_pose_input_port())
    return position_sensor, heading_sensor


def add_measured_pose(builder, pose_port, position_sensor: Optional[PositionSensor],
                      heading_sensor: Optional[HeadingSensor], batch_size: int = 1):
    """The held measured pose ``[x, y, psi]`` (m, m, rad): the latest delivered measurement of
    each channel, stacked by a ``Multiplexer([2, 1])`` (``"measured_pose_multiplexer"``); a
    disabled channel (``None``) takes the exact components from ``pose_port`` through a
    ``Demultiplexer([2, 1])`` (``"exact_pose_demultiplexer"``). With both channels disabled this
    is ``pose_port`` itself. Returns the output port (3).

    For ``batch_size`` N > 1 vehicles (stacked ports: pose 3 N, position 2 N, heading N) one of
    Drake's C++ ``Selector``s (``"measured_pose"``; inputs ``"pose"`` when a channel is disabled,
    ``"position_measurement"``, ``"heading_measurement"`` for the enabled channels) interleaves
    each vehicle's [x, y] and psi. Returns its output port ``"measured_pose"`` (3 N).

    This is what the paper's continuous observer is fed when it runs on a real sensor. Before a
    channel's first delivery (count 0) its components read the exact initial pose.
    """
    if position_sensor is None and heading_sensor is None:
        return pose_port
    N = check_batch_size(batch_size)
    if N > 1:
        return _add_measured_pose_selector(builder, pose_port, position_sensor, heading_sensor,
                                           N)
    multiplexer = builder.AddNamedSystem("measured_pose_multiplexer", Multiplexer([2, 1]))
    demultiplexer = None
    if position_sensor is None or heading_sensor is None:
        demultiplexer = builder.AddNamedSystem("exact_pose_demultiplexer", Demultiplexer([2, 1]))
        builder.Connect(pose_port, demultiplexer.get_input_port())
    position_port = (position_sensor.get_measurement_output_port() if position_sensor is not None
                     else demultiplexer.get_output_port(0))
    heading_port = (heading_sensor.get_measurement_output_port() if heading_sensor is not None
                    else demultiplexer.get_output_port(1))
    builder.Connect(position_port, multiplexer.get_input_port(0))
    builder.Connect(heading_port, multiplexer.get_input_port(1))
    return multiplexer.get_output_port()


def _add_measured_pose_selector(builder, pose_port, position_sensor, heading_sensor, N: int):
    """``add_measured_pose`` for N > 1 vehicles: one ``Selector`` (a copy per entry, in C++)."""
    inputs, sources = [], []  # the Selector's inputs, their upstream ports
    where = {}  # pose component -> (input index, offset of vehicle 0, stride)
    if position_sensor is None or heading_sensor is None:
        inputs.append(SelectorParams.InputPortParams(name="pose", size=3 * N))
        sources.append(pose_port)
        where.update({component: (0, component, 3) for component in range(3)})
    for sensor, channel, components in ((position_sensor, "position", POSITION_COMPONENTS),
                                        (heading_sensor, "heading", HEADING_COMPONENTS)):
        if sensor is not None:
            port = sensor.get_measurement_output_port()
            inputs.append(SelectorParams.InputPortParams(name=f"{channel}_measurement",
                                                         size=len(components) * N))
            sources.append(port)
            where.update({component: (len(inputs) - 1, offset, len(components))
                          for offset, component in enumerate(components)})
    selections = [SelectorParams.OutputSelection(input_port_index=where[c][0],
                                                 input_offset=where[c][1] + i * where[c][2])
                  for i in range(N) for c in range(3)]
    selector = builder.AddNamedSystem("measured_pose", Selector(SelectorParams(
        inputs=inputs, outputs=[SelectorParams.OutputPortParams(
            name="measured_pose", selections=selections)])))
    for index, source in enumerate(sources):
        builder.Connect(source, selector.get_input_port(index))
    return selector.get_output_port()
