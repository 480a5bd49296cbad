"""N ODIN plants (Eq. 1-5) in one system: ``auv_drake.blocks.plant.OdinPlant``'s math on a batch."""

import numpy as np
from pydrake.systems.framework import BasicVector, ContinuousStateIndex, LeafSystem

from auv_drake.blocks.batch import batch_rows, check_batch_size, frozen
from auv_drake.blocks.plant import OdinPlant
from auv_drake.model.vehicle import VehicleConfig, plant_state_derivatives, world_velocity


class BatchOdinPlant(LeafSystem):
    """N ODIN vehicles in the horizontal plane (Eq. 1-5), sharing one ``VehicleConfig``.

    The dynamics are ``auv_drake.model.vehicle.plant_state_derivatives`` on the (N, 6) state
    (see ``OdinPlant`` for the equations and units).

    Input ports (vehicles stacked):
      thrust (4 N): delivered thrust T1..T4 per vehicle, N.
      current (3 N): world-frame current [Vx, Vy, 0] per vehicle, m/s.
      active (N): 1 to integrate the vehicle, 0 to freeze it (zero derivatives).

    Output ports (no feedthrough):
      state (6 N): [x, y, psi, u, v, r] per vehicle.
      pose (3 N): [x, y, psi] per vehicle (m, m, rad).
      world_velocity (3 N): J(psi) nu per vehicle (m/s, m/s, rad/s).

    State (continuous, 6 N): the vehicles' [x, y, psi, u, v, r]; default zero.
    """

    def __init__(self, vehicle: VehicleConfig, batch_size: int):
        super().__init__()
        self.batch_size = N = check_batch_size(batch_size)
        self.vehicle = OdinPlant(vehicle).vehicle  # validated private copy
        self.thrust_input_port = self.DeclareVectorInputPort("thrust", 4 * N)
        self.current_input_port = self.DeclareVectorInputPort("current", 3 * N)
        self.active_input_port = self.DeclareVectorInputPort("active", N)
        self.DeclareContinuousState(BasicVector(np.zeros(6 * N)))
        self.state_output_port = self.DeclareStateOutputPort("state", ContinuousStateIndex(0))
        self.pose_output_port = self.DeclareVectorOutputPort(
            "pose", 3 * N, self._calc_pose, prerequisites_of_calc={self.xc_ticket()})
        self.world_velocity_output_port = self.DeclareVectorOutputPort(
            "world_velocity", 3 * N, self._calc_world_velocity,
            prerequisites_of_calc={self.xc_ticket()})

    def _states(self, context) -> np.ndarray:
        return batch_rows(context.get_continuous_state_vector().get_value(), self.batch_size)

    def DoCalcTimeDerivatives(self, context, derivatives):
        N = self.batch_size
        xdot = plant_state_derivatives(
            self.vehicle, self._states(context),
            batch_rows(self.thrust_input_port.Eval(context), N),
            batch_rows(self.current_input_port.Eval(context), N))
        derivatives.get_mutable_vector().SetFromVector(
            frozen(xdot, self.active_input_port.Eval(context)).ravel())

    def _calc_pose(self, context, output):
        output.SetFromVector(self._states(context)[:, :3].ravel())

    def _calc_world_velocity(self, context, output):
        output.SetFromVector(world_velocity(self._states(context)).ravel())
