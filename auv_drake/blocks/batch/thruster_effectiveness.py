"""N thruster-effectiveness estimators (Kalman filter on the losses, single-fault
hypotheses, fault flags) in one sampled system."""

import copy

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem

from auv_drake.blocks.batch import batch_rows, check_batch_size
from auv_drake.blocks.thruster_effectiveness import (
    ThrusterEffectivenessEstimator,
    ThrusterEffectivenessEstimatorConfig,
)
from auv_drake.model.vehicle import VehicleConfig


class BatchThrusterEffectivenessEstimator(LeafSystem):
    """N ``ThrusterEffectivenessEstimator`` s sharing the vehicle and the estimator config.

    The update is ``ThrusterEffectivenessEstimator.step`` (the filter of Eq. 1 over one period,
    the random walk on k, the current's Eq. 36 fluctuation, the bank of single-fault hypotheses
    and the flags; see that module) called on the (N, S) states and (N, k) inputs: each
    vehicle's branches (a gated innovation, an isolated jump, a dead thruster) are per-row
    selections, so every row is that vehicle's single-run update. The outputs are the single
    block's (``estimate_of``, ``uncertainty_of``, ... on the rows).

    Input ports (vehicles stacked):
      thrust_command (4 N, N): the thrust sent (what the observer would be told).
      pose (3 N): [x, y, psi] (m, m, rad), the controller's pose.
      world_velocity_estimate (3 N): the observer's eta_dot_hat (m/s, m/s, rad/s), world.
      active (N): 1 to run, 0 to hold the vehicle's state (a frozen vehicle).
    Output ports (from discrete state, no feedthrough, except the last):
      effectiveness_estimate (4 N): k_hat_i in [0, 1].
      effectiveness_uncertainty (4 N): the filter's standard deviation of k_hat_i.
      fault_flags (4 N): 1 while thruster i is flagged, else 0.
      fault_flag_times (4 N, s): when flag i last rose, -1 if never.
      current_estimate (2 N, m/s): the world current m + d.
      estimated_delivered_thrust (4 N, N): (1 - k_hat) * thrust_command (feedthrough).
    State: one discrete group, S N (vehicle i's single-block state vector at rows i), updated
    every ``config.period`` from t = 0.
    """

    def __init__(self, vehicle: VehicleConfig, config: ThrusterEffectivenessEstimatorConfig,
                 batch_size: int):
        super().__init__()
        self.batch_size = N = check_batch_size(batch_size)
        self.estimator = estimator = ThrusterEffectivenessEstimator(
            vehicle, copy.deepcopy(config))  # the equations
        self.period = config.period
        self._state_index = self.DeclareDiscreteState(np.tile(estimator.initial_state(), N))
        self.thrust_command_input_port = self.DeclareVectorInputPort("thrust_command", 4 * N)
        self.pose_input_port = self.DeclareVectorInputPort("pose", 3 * N)
        self.world_velocity_estimate_input_port = self.DeclareVectorInputPort(
            "world_velocity_estimate", 3 * N)
        self.active_input_port = self.DeclareVectorInputPort("active", N)
        state_ticket = {self.xd_ticket()}
        for name, size, of in (
                ("effectiveness_estimate", 4, estimator.estimate_of),
                ("effectiveness_uncertainty", 4, estimator.uncertainty_of),
                ("fault_flags", 4, estimator.flags_of),
                ("fault_flag_times", 4, estimator.flag_times_of),
                ("current_estimate", 2, estimator.current_of)):
            setattr(self, f"{name}_output_port", self.DeclareVectorOutputPort(
                name, size * N, self._output_of(of), prerequisites_of_calc=state_ticket))
        self.estimated_delivered_thrust_output_port = self.DeclareVectorOutputPort(
            "estimated_delivered_thrust", 4 * N, self._calc_delivered,
            prerequisites_of_calc={self.xd_ticket(), self.thrust_command_input_port.ticket()})
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=config.period, offset_sec=0.0,
                                                update=self._update)

    def states(self, context) -> np.ndarray:
        """The (N, S) estimator states held in ``context`` (a copy)."""
        return self._rows(context).copy()

    def _rows(self, context) -> np.ndarray:
        return batch_rows(context.get_discrete_state(self._state_index).get_value(),
                          self.batch_size)

    def _output_of(self, of):
        def calc(context, output):
            output.SetFromVector(of(self._rows(context)).ravel())
        return calc

    def _calc_delivered(self, context, output):
        thrust = batch_rows(self.thrust_command_input_port.Eval(context), self.batch_size)
        output.SetFromVector(self.estimator.delivered_thrust_of(self._rows(context),
                                                                thrust).ravel())

    def _update(self, context, discrete_state):
        N = self.batch_size
        held = self._rows(context)
        state = self.estimator.step(
            held, context.get_time(),
            batch_rows(self.thrust_command_input_port.Eval(context), N),
            batch_rows(self.pose_input_port.Eval(context), N),
            batch_rows(self.world_velocity_estimate_input_port.Eval(context), N))
        active = self.active_input_port.Eval(context) > 0.5
        if not active.all():
            state = np.where(active[:, None], state, held)
        discrete_state.set_value(self._state_index, state.ravel())
        return EventStatus.Succeeded()
