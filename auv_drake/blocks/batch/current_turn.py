"""N currents turned about the vertical (``CurrentDirectionTurn``) in one system."""

import numpy as np
from pydrake.systems.framework import LeafSystem

from auv_drake.blocks.batch import batch_rows, check_batch_size
from auv_drake.blocks.current import CurrentTurningConfig, turn_angle, turned_current


class BatchCurrentDirectionTurn(LeafSystem):
    """Each vehicle's world-frame current turned by its own ``delta_i(t)`` (``turn_angle`` of
    its ``CurrentTurningConfig``, rotated by ``turned_current``: ``CurrentDirectionTurn``'s
    math on the turning vehicles' rows).

    ``configs``: one ``CurrentTurningConfig`` per vehicle (validated); a vehicle whose turn is
    disabled (rate 0) gets its source's current through unchanged, bit for bit.

    Input port: current (3 N): the sources' [Vx, Vy, Vz] per vehicle, world frame, m/s.
    Output port: current (3 N): the turned currents, m/s; feedthrough from time and the input.
    No state (nothing to freeze: a frozen vehicle's plant ignores its current).
    """

    def __init__(self, configs):
        super().__init__()
        configs = list(configs)
        self.batch_size = N = check_batch_size(len(configs))
        for i, config in enumerate(configs):
            if not isinstance(config, CurrentTurningConfig):
                raise TypeError(f"BatchCurrentDirectionTurn: vehicle {i}'s turn must be a "
                                f"CurrentTurningConfig, got {type(config).__name__}")
            config.validate()
        self._turning = np.array([i for i, config in enumerate(configs) if config.enabled],
                                 dtype=int)
        turning = [configs[i] for i in self._turning]
        self._rate = np.array([config.rate for config in turning], dtype=float)
        self._start_time = np.array([config.start_time for config in turning], dtype=float)
        self._end_time = np.array([config.end_time for config in turning], dtype=float)
        self.current_input_port = self.DeclareVectorInputPort("current", 3 * N)
        self.current_output_port = self.DeclareVectorOutputPort(
            "current", 3 * N, self._calc_current,
            prerequisites_of_calc={self.time_ticket(), self.current_input_port.ticket()})

    def _calc_current(self, context, output):
        current = batch_rows(self.current_input_port.Eval(context), self.batch_size).copy()
        if self._turning.size:
            delta = turn_angle(context.get_time(), self._rate, self._start_time,
                               self._end_time)
            current[self._turning] = turned_current(current[self._turning], delta)
        output.SetFromVector(current.ravel())
