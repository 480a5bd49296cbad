"""N sliding-mode velocity observers (Eq. 17, 18, 27) in one system."""

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from auv_drake.blocks.batch import batch_rows, check_batch_size, frozen
from auv_drake.blocks.observer import SlidingModeObserver, SlidingModeObserverConfig
from auv_drake.model.vehicle import VehicleConfig


class BatchSlidingModeObserver(LeafSystem):
    """N sliding-mode observers of the world-frame velocity sharing one set of gains.

    The equations are ``SlidingModeObserver.estimate_derivatives`` (Eq. 17, 18) and
    ``world_velocity_estimate`` (Eq. 27) of one observer built from the same ``vehicle`` and
    ``params``, evaluated on (N, k) arrays.

    Input ports (vehicles stacked):
      measured_pose (3 N): eta per vehicle (m, m, rad).
      thrust_command (4 N): the saturated command per vehicle, N (never told about faults).
      unknown_dynamics_estimate (3 N): F_hat per vehicle (m/s^2, m/s^2, rad/s^2).
      active (N): 1 to integrate, 0 to freeze.

    Output ports (state only, no feedthrough):
      world_velocity_estimate (3 N): eta_dot_hat per vehicle (m/s, m/s, rad/s).
      pose_estimate (3 N): zeta1_hat per vehicle (m, m, rad).

    State (continuous, 6 N): [zeta1_hat; zeta2_hat] per vehicle, initially
    ``params.initial_estimate``.
    """

    def __init__(self, vehicle: VehicleConfig, params: SlidingModeObserverConfig,
                 batch_size: int):
        super().__init__()
        self.batch_size = N = check_batch_size(batch_size)
        self.observer = SlidingModeObserver(vehicle, params)  # the equations
        self.measured_pose_input_port = self.DeclareVectorInputPort("measured_pose", 3 * N)
        self.thrust_command_input_port = self.DeclareVectorInputPort("thrust_command", 4 * N)
        self.unknown_dynamics_estimate_input_port = self.DeclareVectorInputPort(
            "unknown_dynamics_estimate", 3 * N)
        self.active_input_port = self.DeclareVectorInputPort("active", N)
        initial = np.tile(np.asarray(self.observer.params.initial_estimate, dtype=float), N)
        self.DeclareContinuousState(BasicVector(initial))
        self.world_velocity_estimate_output_port = self.DeclareVectorOutputPort(
            "world_velocity_estimate", 3 * N, self._calc_world_velocity_estimate,
            prerequisites_of_calc={self.xc_ticket()})
        self.pose_estimate_output_port = self.DeclareVectorOutputPort(
            "pose_estimate", 3 * N, self._calc_pose_estimate,
            prerequisites_of_calc={self.xc_ticket()})

    def _estimates(self, context) -> np.ndarray:
        return batch_rows(context.get_continuous_state_vector().get_value(), self.batch_size)

    def DoCalcTimeDerivatives(self, context, derivatives):
        N = self.batch_size
        xdot = self.observer.estimate_derivatives(
            self._estimates(context),
            batch_rows(self.measured_pose_input_port.Eval(context), N),
            batch_rows(self.thrust_command_input_port.Eval(context), N),
            batch_rows(self.unknown_dynamics_estimate_input_port.Eval(context), N))
        derivatives.get_mutable_vector().SetFromVector(
            frozen(xdot, self.active_input_port.Eval(context)).ravel())

    def _calc_world_velocity_estimate(self, context, output):
        estimates = self._estimates(context)
        output.SetFromVector(self.observer.world_velocity_estimate(estimates).ravel())

    def _calc_pose_estimate(self, context, output):
        output.SetFromVector(self._estimates(context)[:, :3].ravel())
