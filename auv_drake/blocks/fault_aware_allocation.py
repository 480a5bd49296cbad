"""Fault-aware thruster allocation: a box-constrained QP on the estimated effectiveness.

With ``e = 1 - k_hat`` (the estimated effectiveness of each thruster,
``ThrusterEffectivenessEstimator``) and ``A = B diag(e)`` the estimated delivered-force matrix,
the allocation solves, every time its inputs change (they are held by the controller and
estimator, both sampled):

    min_u ||W (tau - A u)||^2 + eps ||u||^2    subject to  reverse_i <= u_i <= forward_i

(n thrusters, B 3xn; each thruster's own reverse and forward limits) by default with an exact
active-set method (``auv_drake.model.box_qp``: n variables, a few nxn solves, the KKT conditions
met to rounding), or, with ``solver: clarabel``, with Drake's
``MathematicalProgram`` and ``ClarabelSolver`` (an interior-point conic solver that ships with
Drake; OSQP's default tolerance is coarser). The active set's cost is never above Clarabel's,
which stops within its tolerance of it; their u differ most along the direction only the
effort term weighs (Q's smallest eigenvalue is 2 eps). docs/allocation.md gives the measured
agreement and cost (``diagrams/allocation_benchmark.py``). When the error-free minimum-norm
allocation ``A^+ tau`` fits the limits it is returned directly: it is the eps -> 0 limit of the
QP's solution, and with healthy thrusters it is the paper's ``B^+ tau`` (so this allocation
equals ``sat(B^+ tau)`` whenever no thruster is degraded and tau fits).

A thruster estimated to deliver less than ``dead_effectiveness`` of its command is switched off
(its bounds set to 0): commanding a nearly dead thruster at its limit buys a few newtons.
"""

import dataclasses
from typing import List

import numpy as np
from pydrake.solvers import ClarabelSolver, MathematicalProgram
from pydrake.systems.framework import LeafSystem

from auv_drake.blocks.allocation import ThrusterAllocationConfig, check_limit_count
from auv_drake.blocks.stacked import batch_rows, check_batch_size
from auv_drake.model.box_qp import BoxQpError, solve_box_qp, solve_box_qp_batch
from auv_drake.model.rows import matvec_rows, transpose_rows
from auv_drake.model.validation import check_choice, check_config, check_number, check_vector, \
    validated_copy
from auv_drake.model.vehicle import VehicleConfig, matvec


#: Sane ranges of a force-error weight and of the effort weight.
MIN_WEIGHT, MAX_WEIGHT = 1e-3, 1e3
MIN_EFFORT_WEIGHT, MAX_EFFORT_WEIGHT = 1e-9, 1e6
#: The QP's solvers: the exact active set (``auv_drake.model.box_qp``) or Drake's Clarabel.
SOLVERS = ("active_set", "clarabel")


@dataclasses.dataclass
class FaultAwareAllocationConfig:
    """Weights of the fault-aware allocation's QP (the thrust limits are the scenario's
    ``allocation.thrust_limits`` and ``allocation.reverse_thrust_limits``)."""

    # Diagonal of W on the force error [X (1/N), Y (1/N), N (1/(N m))], each > 0.
    force_error_weights: List[float] = dataclasses.field(
        default_factory=lambda: [1.0, 1.0, 3.0])
    # Effort weight eps on ||u||^2, (1/N)^2 relative to W; > 0, small.
    effort_weight: float = 1e-4
    # A thruster with estimated effectiveness 1 - k_hat below this is switched off, in [0, 1).
    dead_effectiveness: float = 0.35
    # The QP's solver: "active_set" (exact, ``auv_drake.model.box_qp``) or "clarabel" (Drake's
    # ClarabelSolver through MathematicalProgram).
    solver: str = "active_set"

    def validate(self, key: str = "") -> None:
        """Raises ValueError naming the field if a value is unusable."""
        name = key or type(self).__name__
        # The QP's Hessian is B^T W^2 B + eps I: beyond these ranges its conditioning (or W^2
        # itself) overflows and the solver fails at the first sample.
        check_vector(f"{name}.force_error_weights", self.force_error_weights, 3,
                     labels="X, Y, N", minimum=0, strict=True, floor=MIN_WEIGHT,
                     ceiling=MAX_WEIGHT)
        check_number(f"{name}.effort_weight", self.effort_weight, 0, strict=True,
                     floor=MIN_EFFORT_WEIGHT, ceiling=MAX_EFFORT_WEIGHT)
        check_number(f"{name}.dead_effectiveness", self.dead_effectiveness, 0, maximum=1,
                     strict_maximum=True)
        check_choice(f"{name}.solver", self.solver, SOLVERS)


def _decomposition(A):
    """(U, singular values, V^T, full row rank) of A's thin SVD (the rank test of numpy's
    matrix_rank); broadcasts over a leading axis of vehicles."""
    U, singular, Vt = np.linalg.svd(A, full_matrices=False)
    full_rank = (singular > singular[..., :1] * max(A.shape[-2:]) * np.finfo(float).eps).all(
        axis=-1)
    return U, singular, Vt, full_rank


class BoxConstrainedAllocationProblem:
    """The QP of the module doc, built once; :meth:`solve` updates its coefficients."""

    def __init__(self, thruster_matrix, thrust_limits, config: FaultAwareAllocationConfig,
                 reverse_thrust_limits=None):
        check_config(config)
        self._B = np.asarray(thruster_matrix, dtype=float)
        self._limits = np.asarray(thrust_limits, dtype=float)
        # -reverse (> 0): bounds() negates it back, so symmetric limits give exactly -limits.
        self._reverse_magnitudes = (self._limits if reverse_thrust_limits is None else
                                    -np.asarray(reverse_thrust_limits, dtype=float))
        n = self._B.shape[1]
        if self._limits.shape != (n,) or self._reverse_magnitudes.shape != (n,):
            raise ValueError(f"BoxConstrainedAllocationProblem: thrust limits must have {n} "
                             f"entries (one per column of B), got {list(self._limits)} and "
                             f"{reverse_thrust_limits!r}")
        self._W2 = np.diag(np.asarray(config.force_error_weights, dtype=float) ** 2)
        self._eps = config.effort_weight
        self._dead = config.dead_effectiveness
        self._solver_name = config.solver
        self._program = MathematicalProgram()
        self._u = self._program.NewContinuousVariables(n, "u")
        self._cost = self._program.AddQuadraticCost(
            np.eye(n), np.zeros(n), self._u, is_convex=True).evaluator()
        self._bounds = self._program.AddBoundingBoxConstraint(
            -self._reverse_magnitudes, self._limits, self._u).evaluator()
        self._solver = ClarabelSolver()
        self._cached_decomposition = None  # (A's live columns as bytes, their decomposition)

    def effectiveness_used(self, effectiveness_loss) -> np.ndarray:
        """e = 1 - k_hat, clipped to [0, 1], with thrusters below ``dead_effectiveness`` at 0
        ((n,) or an (N, n) batch)."""
        e = np.clip(1.0 - np.asarray(effectiveness_loss, dtype=float), 0.0, 1.0)
        e[e < self._dead] = 0.0
        return e

    def unallocated_force(self, generalized_force, effectiveness_loss, thrust) -> np.ndarray:
        """tau - B diag(e) u, e of :meth:`effectiveness_used` (exact, for the hedge; (N, 3)
        for a batch)."""
        e = self.effectiveness_used(effectiveness_loss)
        return np.asarray(generalized_force, dtype=float) - matvec(self._B,
                                                                   e * np.asarray(thrust))

    def cost(self, generalized_force, effectiveness_loss, thrust) -> float:
        """The QP's objective ||W (tau - A u)||^2 + eps ||u||^2 at u = ``thrust``."""
        error = self.unallocated_force(generalized_force, effectiveness_loss, thrust)
        thrust = np.asarray(thrust, dtype=float)
        return float(error @ self._W2 @ error + self._eps * thrust @ thrust)

    def bounds(self, e):
        """(lower, upper) bounds on u for effectiveness ``e``: each thruster's reverse and
        forward limits, both 0 for a dead thruster."""
        return (-np.where(e > 0.0, self._reverse_magnitudes, 0.0),
                np.where(e > 0.0, self._limits, 0.0))

    def minimum_norm(self, A, tau, alive, lower, upper):
        """(u, fits): the error-free minimum-norm allocation A^+ tau over the thrusters
        ``alive`` (an (n,) mask shared by the rows), 0 for the others, and whether it exists
        (A's live columns of full row rank) and fits ``[lower, upper]``. Broadcasts over a
        leading axis of vehicles (A (N, 3, n), tau (N, 3), bounds (N, n) -> (N, n), (N,)). For
        one vehicle the SVD of A's live columns is kept while they stay the same."""
        u = np.zeros(A.shape[:-2] + A.shape[-1:])
        A_alive = A[..., alive]
        if A_alive.shape[-1] < A.shape[-2]:
            return u, np.zeros(A.shape[:-2], dtype=bool)
        if A.ndim == 2:  # one vehicle: A's SVD is kept until A changes
            U, singular, Vt, full_rank = self._decomposition(A_alive)
            if not full_rank:
                return u, full_rank
            u[alive] = Vt.T @ ((U.T @ tau) / singular)
            return u, bool(((u >= lower) & (u <= upper)).all())
        U, singular, Vt, full_rank = _decomposition(A_alive)
        with np.errstate(divide="ignore", invalid="ignore"):  # rank-deficient rows: unused
            projected = matvec_rows(transpose_rows(U), tau) / singular
            u[..., alive] = matvec_rows(transpose_rows(Vt), projected)
        return u, full_rank & np.all((u >= lower) & (u <= upper), axis=-1)

    def _decomposition(self, A_alive):
        """:func:`_decomposition` of one vehicle's live columns, recomputed only when they
        change (the estimate moves slowly or not at all: a healthy vehicle's stays at B)."""
        key = A_alive.tobytes()
        if self._cached_decomposition is None or self._cached_decomposition[0] != key:
            self._cached_decomposition = (key, _decomposition(A_alive))
        return self._cached_decomposition[1]

    def qp_coefficients(self, A, tau):
        """(Q, b) of the QP for A = B diag(e) and tau (broadcasts over a leading axis)."""
        A_T = transpose_rows(A)
        # 0.5 u^T Q u + b^T u = ||W (tau - A u)||^2 + eps ||u||^2 - const.
        Q = 2.0 * (A_T @ self._W2 @ A + self._eps * np.eye(A.shape[-1]))
        b = matvec_rows(-2.0 * A_T @ self._W2, tau)
        return Q, b

    def solve(self, generalized_force, effectiveness_loss, use_qp_only: bool = False):
        """(u, A) for tau = ``generalized_force`` and k_hat = ``effectiveness_loss``.

        ``use_qp_only`` skips the exact minimum-norm path (tests compare the two). For a batch
        ((N, 3) forces and (N, n) losses) see :meth:`solve_batch`."""
        tau = np.asarray(generalized_force, dtype=float)
        if tau.ndim > 1:
            return self.solve_batch(tau, effectiveness_loss, use_qp_only)
        e = self.effectiveness_used(effectiveness_loss)
        A = self._B * e
        alive = e > 0.0
        lower, upper = self.bounds(e)
        if not use_qp_only:
            u, fits = self.minimum_norm(A, tau, alive, lower, upper)
            if fits:
                return u, A
        Q, b = self.qp_coefficients(A, tau)
        if self._solver_name == "active_set":
            try:
                return solve_box_qp(Q, b, lower, upper), A
            except BoxQpError as error:
                raise RuntimeError(f"fault-aware allocation: {error}, for tau = {tau}, "
                                   f"k_hat = {effectiveness_loss}") from None
        self._cost.UpdateCoefficients(Q, b)
        self._bounds.set_bounds(lower, upper)
        result = self._solver.Solve(self._program)
        if not result.is_success():
            raise RuntimeError(f"fault-aware allocation: {self._solver.solver_id().name()} "
                               f"failed ({result.get_solution_result()}) for tau = {tau}, "
                               f"k_hat = {effectiveness_loss}")
        return np.clip(result.GetSolution(self._u), lower, upper), A

    def solve_batch(self, generalized_force, effectiveness_loss, use_qp_only: bool = False):
        """(u (N, n), A (N, 3, n)) for N vehicles' forces (N, 3) and losses (N, n), each row
        :meth:`solve`'s. The minimum-norm path is vectorised (one stacked SVD per pattern of
        live thrusters); the rows it does not serve (a saturated or rank-deficient allocation)
        are solved together by ``solve_box_qp_batch`` (active_set), and only the rows it
        does not serve either, or every row with ``solver: clarabel``, one by one by
        :meth:`solve` (a per-vehicle loop over those rows only). A row with a non-finite force or
        loss gets NaN thrust (the batch's monitor then stops that vehicle) instead of raising
        for the whole batch."""
        tau = np.asarray(generalized_force, dtype=float)
        k_hat = np.asarray(effectiveness_loss, dtype=float)
        e = self.effectiveness_used(k_hat)
        A = self._B * e[..., None, :]
        lower, upper = self.bounds(e)
        u = np.full(e.shape, np.nan)
        finite = np.all(np.isfinite(tau), axis=-1) & np.all(np.isfinite(k_hat), axis=-1)
        served = ~finite
        if not use_qp_only:
            alive = e > 0.0
            code = alive @ (1 << np.arange(alive.shape[-1]))  # the live thrusters as bits
            for value in np.unique(code[finite]):
                rows = np.flatnonzero((code == value) & finite)
                u_rows, fits = self.minimum_norm(A[rows], tau[rows], alive[rows[0]],
                                                 lower[rows], upper[rows])
                u[rows[fits]] = u_rows[fits]
                served[rows[fits]] = True
        rows = np.flatnonzero(~served)
        if rows.size and self._solver_name == "active_set":
            Q, b = self.qp_coefficients(A[rows], tau[rows])
            u_rows, found = solve_box_qp_batch(Q, b, lower[rows], upper[rows])
            u[rows[found]] = u_rows[found]
            rows = rows[~found]
        for row in rows:  # Clarabel, or what solve_box_qp_batch does not serve (it raises there)
            u[row] = self.solve(tau[row], k_hat[row], use_qp_only=True)[0]
        return u, A


class FaultAwareAllocation(LeafSystem):
    """Allocation on the estimated thruster effectiveness (box-constrained QP, module doc), for
    one vehicle or N sharing B, the thrust limits and the QP's weights (``batch_size``).

    Input ports (N vehicles' vectors stacked: vehicle i's at [i k, (i + 1) k)):
      - ``generalized_force`` (3 N, body frame): tau = [X (N), Y (N), N (N m)].
      - ``effectiveness_estimate`` (n N): k_hat_i in [0, 1] (the estimator's discrete state;
        n = B's columns).
    Output ports (direct feedthrough from both inputs; both come from discrete state upstream,
    so no algebraic loop; the solve is cached until an input changes):
      - ``thrust_command`` (n N, N): the QP's u, reverse_thrust_limits[i] <= u_i <=
        thrust_limits[i].
      - ``unallocated_force`` (3 N, body, [N, N, N m]): tau - B diag(1 - k_hat) u, the force
        the allocation expects not to deliver (with the dead thrusters' e at 0), for the hedge.

    One vehicle is solved by :meth:`BoxConstrainedAllocationProblem.solve` on its (k,) vectors
    (which raises naming the problem if the QP fails); N by its ``solve_batch`` on (N, k) rows:
    the minimum-norm allocation vectorised (one stacked SVD per pattern of live thrusters), the
    rows it does not serve (a saturated command, fewer than three live thrusters) solved
    together by ``box_qp.solve_box_qp_batch``, only a row neither serves one by one; a vehicle
    with a non-finite force gets NaN thrust (the batch's monitor then freezes it) rather than
    stopping the batch.

    No state. Parameters: ``VehicleConfig`` (B), ``ThrusterAllocationConfig`` (limits),
    ``FaultAwareAllocationConfig`` (weights).
    """

    def __init__(self, vehicle: VehicleConfig = None, limits: ThrusterAllocationConfig = None,
                 config: FaultAwareAllocationConfig = None, batch_size: int = 1):
        super().__init__()
        self.batch_size = N = check_batch_size(batch_size)
        vehicle = validated_copy(vehicle, VehicleConfig)
        limits = validated_copy(limits, ThrusterAllocationConfig)
        self._config = config = validated_copy(config, FaultAwareAllocationConfig)
        B = vehicle.thruster_matrix_array()
        self.num_thrusters = n = B.shape[1]
        check_config(limits, n)
        check_limit_count(limits, n, "FaultAwareAllocation")
        self._problem = BoxConstrainedAllocationProblem(
            B, limits.thrust_limits, config, limits.lower_limits())
        self.generalized_force_input_port = self.DeclareVectorInputPort(
            "generalized_force", 3 * N)
        self.effectiveness_estimate_input_port = self.DeclareVectorInputPort(
            "effectiveness_estimate", n * N)
        tickets = {self.generalized_force_input_port.ticket(),
                   self.effectiveness_estimate_input_port.ticket()}
        self.thrust_command_output_port = self.DeclareVectorOutputPort(
            "thrust_command", n * N, self._calc_thrust_command, prerequisites_of_calc=tickets)
        self.unallocated_force_output_port = self.DeclareVectorOutputPort(
            "unallocated_force", 3 * N, self._calc_unallocated_force,
            prerequisites_of_calc=tickets)

    @property
    def problem(self) -> BoxConstrainedAllocationProblem:
        return self._problem

    def _rows(self, value):
        """A port value as one vehicle's (k,) vector or N vehicles' (N, k) rows."""
        return value if self.batch_size == 1 else batch_rows(value, self.batch_size)

    def _calc_thrust_command(self, context, output):
        tau = self._rows(self.generalized_force_input_port.Eval(context))
        k_hat = self._rows(self.effectiveness_estimate_input_port.Eval(context))
        u, _ = self._problem.solve(tau, k_hat)
        output.SetFromVector(u.reshape(-1))

    def _calc_unallocated_force(self, context, output):
        tau = self._rows(self.generalized_force_input_port.Eval(context))
        k_hat = self._rows(self.effectiveness_estimate_input_port.Eval(context))
        u = self._rows(self.thrust_command_output_port.Eval(context))  # cached
        output.SetFromVector(self._problem.unallocated_force(tau, k_hat, u).reshape(-1))
