"""A sampled, noisy, biased, failing velocity measurement (for the baseline controllers).

The paper has no velocity sensor at all (its point: the observer replaces it).
:class:`VelocitySensor` measures the world-frame velocity ``eta_dot`` for the baseline controllers
that feed back a measured velocity (``auv_drake.blocks.baselines``), with noise, a bias and dropouts (a
failing velocity log, the paper's motivation). The pose sensors are in ``auv_drake.blocks.pose_sensor``.

It is a zero-order hold: every ``sample_period`` a periodic discrete update takes a sample and
holds it; the output is that held state (no direct feedthrough, so the sensor never closes an
algebraic loop). Noise sample ``k`` is a pure function of (scenario seed, the sensor's stream
number, k) (:func:`standard_normal_sample`): the same seed gives the same noise bit for bit,
samples can be redrawn in any order, and the noise is independent of the pose sensors' and of the
ocean current's (a different SeedSequence entropy).

Sampling and the controller. The sensor and the sampled controllers update on the same time grid
(offset 0); Drake runs simultaneous discrete updates on the state from before the update, so a
controller sampling at ``t_N`` reads the measurement taken at ``t_N - sample_period``: one sample
of delay, as a real sampled sensor would have.
"""

# No `from __future__ import annotations`: yaml_load_typed needs real type hints on the configs.
import dataclasses
from typing import List

import numpy as np
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from auv_drake.model.seeding import sample_index, seeded_generator
from auv_drake.model.validation import MAX_PERIOD, MAX_SPEED, MIN_PERIOD, check_choice, \
    check_number, check_vector, validated_copy

#: SeedSequence stream numbers, so each random signal of a scenario has its own stream (101 was
#: the retired held-pose sensor's; the pose sensors use 111 and 112).
VELOCITY_SENSOR_STREAM = 102
VELOCITY_DROPOUT_STREAM = 103

#: The ``dropout_mode`` values of VelocitySensorConfig.
DROPOUT_MODES = ("hold", "zero")


def standard_normal_sample(seed: int, stream: int, k: int, size: int = 3) -> np.ndarray:
    """``size`` standard normal numbers for sample ``k`` of ``stream``: a pure function of
    (seed, stream, k) through its own PCG64 generator (``seeding.seeded_generator``, entropy
    [seed, stream, k])."""
    return seeded_generator(seed, stream, k).standard_normal(size)


def uniform_sample(seed: int, stream: int, k: int) -> float:
    """One uniform number in [0, 1) for sample ``k`` of ``stream`` (same scheme as above)."""
    return float(seeded_generator(seed, stream, k).random())


@dataclasses.dataclass
class DropoutWindow:
    """A time window during which the velocity sensor delivers no new sample."""

    # Start of the dropout, s.
    start_time: float = 0.0
    # End of the dropout, s (> start_time).
    end_time: float = 1.0

    def validate(self, key: str = "DropoutWindow"):
        name = key
        check_number(f"{name}.start_time", self.start_time)
        check_number(f"{name}.end_time", self.end_time)
        if not self.end_time > self.start_time:
            raise ValueError(f"{name}.end_time must be > start_time ({self.start_time}), "
                             f"got {self.end_time}")

    def contains(self, t: float) -> bool:
        return self.start_time <= t < self.end_time


@dataclasses.dataclass
class VelocitySensorConfig:
    """A sampled world-frame velocity measurement (``VelocitySensor``): noise, bias, dropouts.

    It measures ``eta_dot = J(psi) nu`` (m/s, m/s, rad/s; think of a DVL rotated by a compass) and
    is built only when a controller feeds back measured velocity. During a dropout (a listed
    window, or a random sample lost with ``dropout_probability``) the output holds its last value
    (``dropout_mode: hold``) or reads zero (``zero``).
    """

    # Sample period of the zero-order hold, s (> 0).
    sample_period: float = 0.01
    # Standard deviation of the Gaussian noise per axis [m/s, m/s, rad/s] (>= 0).
    noise_std: List[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])
    # Constant bias added to every sample, per axis [m/s, m/s, rad/s].
    bias: List[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])
    # Windows with no measurement.
    dropouts: List[DropoutWindow] = dataclasses.field(default_factory=list)
    # Probability that any one sample is lost, in [0, 1) (seeded like the noise).
    dropout_probability: float = 0.0
    # What a lost sample reads: "hold" (the last good sample) or "zero".
    dropout_mode: str = "hold"

    def validate(self, key: str = "VelocitySensorConfig"):
        """Raises ValueError naming the field (``<key>.<field>``) if a value is out of range."""
        name = key
        check_number(f"{name}.sample_period", self.sample_period, 0, strict=True,
                     floor=MIN_PERIOD, ceiling=MAX_PERIOD)
        check_vector(f"{name}.noise_std", self.noise_std, 3, "x, y, psi", minimum=0,
                     ceiling=MAX_SPEED)
        check_vector(f"{name}.bias", self.bias, 3, "x, y, psi", minimum=-MAX_SPEED,
                     maximum=MAX_SPEED)
        for index, window in enumerate(self.dropouts):
            window.validate(f"{name}.dropouts[{index}]")
        check_number(f"{name}.dropout_probability", self.dropout_probability, 0,
                     maximum=1, strict_maximum=True)
        check_choice(f"{name}.dropout_mode", self.dropout_mode, DROPOUT_MODES)


class VelocitySensor(LeafSystem):
    """Sampled world-frame velocity with noise, bias and dropouts (a failing velocity log).

    ``measured = eta_dot(t_k) + bias + N(0, diag(noise_std^2))`` at each good sample; at a lost
    sample (inside a dropout window, or lost at random with ``dropout_probability``) the output
    holds the last good value (``dropout_mode = "hold"``) or reads zero (``"zero"``).

    Input port ``"world_velocity"`` (3): ``eta_dot`` (m/s, m/s, rad/s), world frame (plant).
    Output ports (from discrete state: no direct feedthrough):
      ``"measured_velocity"`` (3): the held measurement (same units).
      ``"valid"`` (1): 1 if the held value is a fresh sample, 0 during a dropout.

    State: discrete ``measured_velocity`` (3) and ``valid`` (1); initialization and periodic
    updates every ``sample_period`` (offset 0). A dropout at the very first sample holds zero.

    Parameters: ``VelocitySensorConfig`` (validated, copied) and ``seed`` (the scenario's).
    """

    def __init__(self, config: VelocitySensorConfig = None, seed: int = 0):
        super().__init__()
        self.config = config = validated_copy(config, VelocitySensorConfig)
        self.seed = int(seed)
        self._noise_std = np.asarray(config.noise_std, dtype=float)
        self._bias = np.asarray(config.bias, dtype=float)
        self.world_velocity_input_port = self.DeclareVectorInputPort("world_velocity", 3)
        self._measurement_index = self.DeclareDiscreteState(BasicVector(np.zeros(3)))
        self._valid_index = self.DeclareDiscreteState(BasicVector(np.zeros(1)))
        self.measured_velocity_output_port = self.DeclareStateOutputPort(
            "measured_velocity", self._measurement_index)
        self.valid_output_port = self.DeclareStateOutputPort("valid", self._valid_index)
        self.DeclareInitializationDiscreteUpdateEvent(self._sample)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=config.sample_period, offset_sec=0.0, update=self._sample)

    def is_dropped(self, t: float, k: int) -> bool:
        """Whether sample k (taken at time t) is lost."""
        if any(window.contains(t) for window in self.config.dropouts):
            return True
        probability = self.config.dropout_probability
        return probability > 0.0 and uniform_sample(
            self.seed, VELOCITY_DROPOUT_STREAM, k) < probability

    def noise(self, k: int) -> np.ndarray:
        """The noise added to sample k (m/s, m/s, rad/s), without the bias."""
        if not np.any(self._noise_std):
            return np.zeros(3)
        return self._noise_std * standard_normal_sample(self.seed, VELOCITY_SENSOR_STREAM, k)

    def _sample(self, context, discrete_state):
        t = context.get_time()
        k = sample_index(t, self.config.sample_period)
        if self.is_dropped(t, k):
            if self.config.dropout_mode == "zero":
                discrete_state.set_value(self._measurement_index, np.zeros(3))
            discrete_state.set_value(self._valid_index, np.zeros(1))
        else:
            velocity = self.world_velocity_input_port.Eval(context)
            discrete_state.set_value(self._measurement_index,
                                     velocity + self._bias + self.noise(k))
            discrete_state.set_value(self._valid_index, np.ones(1))
        return EventStatus.Succeeded()
