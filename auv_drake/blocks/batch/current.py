"""The ocean current of N vehicles (Gauss-Markov, Eq. 36; constant; none) in one system."""

import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from auv_drake.blocks.batch import check_batch_size, frozen
from auv_drake.blocks.current import (
    ConstantCurrentConfig,
    GaussMarkovCurrentConfig,
    noise_sample,
    noise_sample_index,
    noise_samples,
)


class BatchOceanCurrent(LeafSystem):
    """One current per vehicle: a first-order Gauss-Markov current ``V_c_dot = -mu V_c + w``
    (Eq. 36, the ``GaussMarkovCurrentLinearSystem`` of the single run: the same held noise
    samples ``noise_sample(config, k)``, drawn with ``noise_samples``, and the same output
    ``[cos beta, sin beta, 0] V_c``), a constant current, or none.

    ``configs``: per vehicle a ``GaussMarkovCurrentConfig`` (seeded), a ``ConstantCurrentConfig``
    or None (no current). The Gauss-Markov ones must share ``sampling_period`` (one periodic
    event holds every vehicle's next sample). ``duration``: the samples of [0, duration] are drawn
    at construction (a pure function of (seed, k); later ones are drawn when needed).

    Input port: active (N): 1 to integrate V_c, 0 to freeze it.
    Output port: current (3 N): [Vx, Vy, 0] per vehicle, world frame, m/s (state only).
    State: continuous V_c (N, m/s; 0 for non-Gauss-Markov vehicles), discrete held noise w (N,
    m/s^2).
    """

    def __init__(self, configs, duration: float = 0.0):
        super().__init__()
        self.batch_size = N = check_batch_size(len(configs))
        self._gauss_markov = [(i, config) for i, config in enumerate(configs)
                              if isinstance(config, GaussMarkovCurrentConfig)]
        periods = {config.sampling_period for _, config in self._gauss_markov}
        if len(periods) > 1:
            raise ValueError(f"BatchOceanCurrent: the Gauss-Markov currents of a batch must share "
                             f"sampling_period, got {sorted(periods)}")
        self._mu = np.zeros(N)
        self._direction = np.zeros((N, 3))
        self._constant = np.zeros((N, 3))
        initial_speed = np.zeros(N)
        for i, config in enumerate(configs):
            if isinstance(config, GaussMarkovCurrentConfig):
                config.validate()
                self._mu[i] = config.mu
                self._direction[i] = [math.cos(config.direction), math.sin(config.direction), 0.0]
                initial_speed[i] = config.initial_speed
            elif isinstance(config, ConstantCurrentConfig):
                config.validate()
                self._constant[i] = config.velocity_world
            elif config is not None:
                raise TypeError(f"BatchOceanCurrent: vehicle {i}'s current must be a "
                                f"GaussMarkovCurrentConfig, ConstantCurrentConfig or None, got "
                                f"{type(config).__name__}")
        self._indices = np.array([i for i, _ in self._gauss_markov], dtype=int)
        self._noise_table = np.zeros((len(self._indices), 0))
        self.active_input_port = self.DeclareVectorInputPort("active", N)
        self.DeclareContinuousState(BasicVector(initial_speed))
        self._noise_state_index = self.DeclareDiscreteState(N)
        self.current_output_port = self.DeclareVectorOutputPort(
            "current", 3 * N, self._calc_current, prerequisites_of_calc={self.xc_ticket()})
        if self._gauss_markov:
            self._period = periods.pop()
            self._extend_noise_table(noise_sample_index(self._gauss_markov[0][1], duration) + 1)
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=self._period, offset_sec=0.0, update=self._hold_noise_samples)
            self.DeclareInitializationDiscreteUpdateEvent(update=self._hold_noise_samples)

    def _extend_noise_table(self, count: int):
        """Draw the samples k < count not drawn yet (a cache of the pure noise_sample)."""
        start = self._noise_table.shape[1]
        if count <= start:
            return
        new = np.array([noise_samples(config, np.arange(start, count))
                        for _, config in self._gauss_markov]).reshape(len(self._indices), -1)
        self._noise_table = np.hstack([self._noise_table, new])

    def _hold_noise_samples(self, context, discrete_state):
        k = noise_sample_index(self._gauss_markov[0][1], context.get_time())
        noise = np.zeros(self.batch_size)
        if k >= 0:
            self._extend_noise_table(k + 1)
            noise[self._indices] = self._noise_table[:, k]
        else:
            noise[self._indices] = [noise_sample(config, k) for _, config in self._gauss_markov]
        discrete_state.get_mutable_vector(self._noise_state_index).SetFromVector(noise)

    def DoCalcTimeDerivatives(self, context, derivatives):
        speed = context.get_continuous_state_vector().get_value()
        noise = context.get_discrete_state(self._noise_state_index).get_value()
        speed_dot = -self._mu * speed + noise  # Eq. 36
        derivatives.get_mutable_vector().SetFromVector(
            frozen(speed_dot[:, None], self.active_input_port.Eval(context)).ravel())

    def _calc_current(self, context, output):
        speed = context.get_continuous_state_vector().get_value()
        output.SetFromVector((speed[:, None] * self._direction + self._constant).ravel())
