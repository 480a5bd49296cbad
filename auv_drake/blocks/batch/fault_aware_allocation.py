"""N fault-aware allocations (a box-constrained QP on the estimated effectiveness) in one
system."""

from pydrake.systems.framework import LeafSystem

from auv_drake.blocks.allocation import ThrusterAllocationConfig
from auv_drake.blocks.batch import batch_rows, check_batch_size
from auv_drake.blocks.fault_aware_allocation import FaultAwareAllocation, FaultAwareAllocationConfig
from auv_drake.model.vehicle import VehicleConfig


class BatchFaultAwareAllocation(LeafSystem):
    """N ``FaultAwareAllocation`` s sharing B, the thrust limits and the QP's weights:
    ``BoxConstrainedAllocationProblem.solve_batch`` and ``unallocated_force`` on (N, 3) forces
    and (N, 4) estimated losses.

    The error-free minimum-norm allocation A^+ tau (the answer whenever it fits the limits) is
    vectorised over the batch (one stacked SVD per pattern of live thrusters). The vehicles it
    does not serve (a saturated command, fewer than three live thrusters) are solved together by
    ``box_qp.solve_box_qp_batch`` (the single run's active-set iteration on all of them at
    once, one stacked reduced solve per group sharing a working set, the 81-set enumeration for
    any not stopped in 8 iterations: its answers to rounding, a few dozen numpy calls per new
    input); only a vehicle neither serves (non-finite or indefinite data) goes one by one to the
    single block's active set (``solve_box_qp``, a per-vehicle loop, which raises naming the
    problem). At N = 50 (10 s paper_estimated runs) the allocation is about an eighth of a
    batch's CPU time, half of it the minimum-norm SVDs. A vehicle with a non-finite force gets
    NaN thrust (the monitor then freezes it) rather than stopping the batch.

    Input ports (vehicles stacked):
      generalized_force (3 N): tau = [X (N), Y (N), N (N m)] per vehicle, body frame.
      effectiveness_estimate (4 N): k_hat_i in [0, 1] per vehicle.
    Output ports (feedthrough from both inputs; cached until one changes):
      thrust_command (4 N, N): the QP's u, |u_i| <= thrust_limits[i].
      unallocated_force (3 N, [N, N, N m]): tau - B diag(1 - k_hat) u (dead thrusters' e at 0).
    No state.
    """

    def __init__(self, vehicle: VehicleConfig, limits: ThrusterAllocationConfig,
                 config: FaultAwareAllocationConfig, batch_size: int):
        super().__init__()
        self.batch_size = N = check_batch_size(batch_size)
        self.allocation = FaultAwareAllocation(vehicle, limits, config)  # the equations
        self.problem = self.allocation.problem
        self.generalized_force_input_port = self.DeclareVectorInputPort(
            "generalized_force", 3 * N)
        self.effectiveness_estimate_input_port = self.DeclareVectorInputPort(
            "effectiveness_estimate", 4 * N)
        tickets = {self.generalized_force_input_port.ticket(),
                   self.effectiveness_estimate_input_port.ticket()}
        self.thrust_command_output_port = self.DeclareVectorOutputPort(
            "thrust_command", 4 * N, self._calc_thrust_command, prerequisites_of_calc=tickets)
        self.unallocated_force_output_port = self.DeclareVectorOutputPort(
            "unallocated_force", 3 * N, self._calc_unallocated_force,
            prerequisites_of_calc=tickets)

    def _inputs(self, context):
        N = self.batch_size
        return (batch_rows(self.generalized_force_input_port.Eval(context), N),
                batch_rows(self.effectiveness_estimate_input_port.Eval(context), N))

    def _calc_thrust_command(self, context, output):
        u, _ = self.problem.solve_batch(*self._inputs(context))
        output.SetFromVector(u.ravel())

    def _calc_unallocated_force(self, context, output):
        tau, k_hat = self._inputs(context)
        u = batch_rows(self.thrust_command_output_port.Eval(context), self.batch_size)  # cached
        output.SetFromVector(self.problem.unallocated_force(tau, k_hat, u).ravel())
