"""N reference models with pseudo-control hedging (Eq. 37) in one system."""

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from auv_drake.blocks.batch import batch_rows, check_batch_size, frozen
from auv_drake.blocks.reference import (
    DESIRED_SIZE,
    REFERENCE_SIZE,
    ReferenceModelConfig,
    _initial_state,
    reference_model_matrices,
)


class BatchReferenceModel(LeafSystem):
    """N second-order reference models with hedging (Eq. 37) sharing one ``ReferenceModelConfig``.

    Each vehicle's model is the linear system of ``reference_model_matrices`` (the matrices the
    single run's ``ReferenceModelLinearSystem`` holds): ``x_dot = A x + B w``, ``y = C x + D w``
    with ``w = [desired, hedge_acceleration]``, applied to the (N, 6) states at once.

    Input ports (vehicles stacked):
      desired (9 N): [eta_d, eta_d_dot, eta_d_ddot] per vehicle (only eta_d is read).
      hedge_acceleration (3 N): the acceleration the thrusters could not deliver, world frame.
      active (N): 1 to integrate, 0 to freeze.

    Output port:
      reference (9 N): [etaR, etaR_dot, etaR_ddot] per vehicle; feedthrough from both signal
        inputs (etaR_ddot), as the single model.

    State (continuous, 6 N): [etaR, etaR_dot] per vehicle, from ``initial_poses`` (N, 3) at rest.
    """

    def __init__(self, config: ReferenceModelConfig, initial_poses):
        super().__init__()
        initial_poses = np.asarray(initial_poses, dtype=float).reshape(-1, 3)
        self.batch_size = N = check_batch_size(len(initial_poses))
        A, B, C, D = reference_model_matrices(config)
        self._A_T, self._B_T, self._C_T, self._D_T = A.T, B.T, C.T, D.T
        self.desired_input_port = self.DeclareVectorInputPort("desired", DESIRED_SIZE * N)
        self.hedge_acceleration_input_port = self.DeclareVectorInputPort(
            "hedge_acceleration", 3 * N)
        self.active_input_port = self.DeclareVectorInputPort("active", N)
        initial = np.concatenate([_initial_state(pose) for pose in initial_poses])
        self.DeclareContinuousState(BasicVector(initial))
        self.reference_output_port = self.DeclareVectorOutputPort(
            "reference", REFERENCE_SIZE * N, self._calc_reference,
            prerequisites_of_calc={self.xc_ticket(), self.desired_input_port.ticket(),
                                   self.hedge_acceleration_input_port.ticket()})

    def _state_and_input(self, context):
        N = self.batch_size
        x = batch_rows(context.get_continuous_state_vector().get_value(), N)
        w = np.hstack([batch_rows(self.desired_input_port.Eval(context), N),
                       batch_rows(self.hedge_acceleration_input_port.Eval(context), N)])
        return x, w

    def DoCalcTimeDerivatives(self, context, derivatives):
        x, w = self._state_and_input(context)
        xdot = x @ self._A_T + w @ self._B_T  # Eq. 37, each row x_dot = A x + B w
        derivatives.get_mutable_vector().SetFromVector(
            frozen(xdot, self.active_input_port.Eval(context)).ravel())

    def _calc_reference(self, context, output):
        x, w = self._state_and_input(context)
        output.SetFromVector((x @ self._C_T + w @ self._D_T).ravel())  # y = C x + D w
