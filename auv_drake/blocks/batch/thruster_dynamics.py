"""N thrusters' rate-limited first-order lags (``ThrusterDynamics``) in one system."""

import numpy as np
from pydrake.systems.framework import BasicVector, ContinuousStateIndex, LeafSystem

from auv_drake.blocks.batch import batch_rows, check_batch_size, frozen
from auv_drake.blocks.thruster_dynamics import (
    ThrusterDynamics,
    ThrusterDynamicsConfig,
    thrust_derivatives,
    thrust_shortfall,
)


class BatchThrusterDynamics(LeafSystem):
    """The thruster lags of N vehicles sharing one ``ThrusterDynamicsConfig``:
    ``u_dot_i = clamp((u_c,i - u_i) / time_constant_i, -rate_limit_i, rate_limit_i)`` per
    thruster (``thruster_dynamics.thrust_derivatives`` on the (N, 4) rows; see
    ``ThrusterDynamics``).

    Input ports (vehicles stacked):
      commanded_thrust (4 N): the allocation's saturated command u_c per vehicle, N.
      active (N): 1 to integrate the vehicle's lag, 0 to freeze it (zero derivatives).

    Output ports:
      thrust (4 N): the state u, what the thrusters deliver to the fault injector, N (no
        feedthrough).
      thrust_shortfall (4 N): u_c - u, N (feedthrough from the command).

    State (continuous, 4 N): u per vehicle; 0 at start, as the single block.
    """

    def __init__(self, config: ThrusterDynamicsConfig, batch_size: int,
                 num_thrusters: int = 4):
        super().__init__()
        self.batch_size = N = check_batch_size(batch_size)
        single = ThrusterDynamics(config, num_thrusters)  # validates; the parameters
        self.config = single.config
        self._inverse_time_constant = np.array(single._inverse_time_constant)
        self._rate_limit = np.array(single._rate_limit)
        self.commanded_thrust_input_port = self.DeclareVectorInputPort(
            "commanded_thrust", num_thrusters * N)
        self.active_input_port = self.DeclareVectorInputPort("active", N)
        self.DeclareContinuousState(BasicVector(np.zeros(num_thrusters * N)))
        self.thrust_output_port = self.DeclareStateOutputPort("thrust", ContinuousStateIndex(0))
        self.thrust_shortfall_output_port = self.DeclareVectorOutputPort(
            "thrust_shortfall", num_thrusters * N, self._calc_thrust_shortfall,
            prerequisites_of_calc={self.xc_ticket(), self.commanded_thrust_input_port.ticket()})

    def DoCalcTimeDerivatives(self, context, derivatives):
        N = self.batch_size
        thrust_dot = thrust_derivatives(
            batch_rows(context.get_continuous_state_vector().get_value(), N),
            batch_rows(self.commanded_thrust_input_port.Eval(context), N),
            self._inverse_time_constant, self._rate_limit)
        derivatives.get_mutable_vector().SetFromVector(
            frozen(thrust_dot, self.active_input_port.Eval(context)).ravel())

    def _calc_thrust_shortfall(self, context, output):
        output.SetFromVector(thrust_shortfall(
            self.commanded_thrust_input_port.Eval(context),
            context.get_continuous_state_vector().get_value()))
