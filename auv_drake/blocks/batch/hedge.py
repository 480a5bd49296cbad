"""N hedge accelerations (pseudo-control hedging, Sec. IV) in one system."""

from pydrake.systems.framework import LeafSystem

from auv_drake.blocks.batch import batch_rows, check_batch_size
from auv_drake.blocks.hedge import HedgeAcceleration
from auv_drake.blocks.thruster_dynamics import undelivered_force
from auv_drake.model.vehicle import VehicleConfig


class BatchHedgeAcceleration(LeafSystem):
    """``J(psi) M^-1 unallocated_force`` for N vehicles (``HedgeAcceleration.hedge_acceleration``).

    ``thrust_shortfall``: True with thruster dynamics whose ``hedge_lag_shortfall`` holds; the
    hedged force is then ``unallocated_force + B thrust_shortfall``
    (``thruster_dynamics.undelivered_force``: what the single run sums with a ``MatrixGain(B)``
    and an ``Adder`` before its hedge), folded in here rather than as an N-block-diagonal gain.

    Input ports: pose (3 N; only psi is read), unallocated_force (3 N; body, N, N, N m), and with
    ``thrust_shortfall`` thrust_shortfall (4 N; u_c - u of ``BatchThrusterDynamics``, N).
    Output port: hedge_acceleration (3 N; world, m/s^2, m/s^2, rad/s^2), feedthrough from every
    input. No state.
    """

    def __init__(self, vehicle: VehicleConfig, batch_size: int, thrust_shortfall: bool = False):
        super().__init__()
        self.batch_size = N = check_batch_size(batch_size)
        self.hedge = HedgeAcceleration(vehicle)  # the equations
        self._thruster_matrix = self.hedge.vehicle.thruster_matrix_array()  # B, 3x4
        self.pose_input_port = self.DeclareVectorInputPort("pose", 3 * N)
        self.unallocated_force_input_port = self.DeclareVectorInputPort(
            "unallocated_force", 3 * N)
        tickets = {self.pose_input_port.ticket(), self.unallocated_force_input_port.ticket()}
        self.thrust_shortfall_input_port = None
        if thrust_shortfall:
            self.thrust_shortfall_input_port = self.DeclareVectorInputPort(
                "thrust_shortfall", self._thruster_matrix.shape[1] * N)
            tickets.add(self.thrust_shortfall_input_port.ticket())
        self.hedge_acceleration_output_port = self.DeclareVectorOutputPort(
            "hedge_acceleration", 3 * N, self._calc_hedge_acceleration,
            prerequisites_of_calc=tickets)

    def _calc_hedge_acceleration(self, context, output):
        N = self.batch_size
        psi = batch_rows(self.pose_input_port.Eval(context), N)[:, 2]
        force = batch_rows(self.unallocated_force_input_port.Eval(context), N)
        if self.thrust_shortfall_input_port is not None:
            force = undelivered_force(
                self._thruster_matrix, force,
                batch_rows(self.thrust_shortfall_input_port.Eval(context), N))
        output.SetFromVector(self.hedge.hedge_acceleration(psi, force).ravel())
