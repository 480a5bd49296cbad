"""Tests of the fault-aware (box-constrained QP) thruster allocation."""

import itertools

import numpy as np
import pytest

from auv_drake.blocks.allocation import ThrusterAllocationConfig
from auv_drake.blocks.fault_aware_allocation import (
    FaultAwareAllocation,
    FaultAwareAllocationConfig,
)
from auv_drake.model.vehicle import VehicleConfig
from conftest import evaluate, feedthrough

# ODIN's B (docs/paper.md §1), written out here rather than read from the vehicle.
B = np.array([[0.7071, -0.7071, -0.7071, 0.7071],
              [0.7071, 0.7071, -0.7071, -0.7071],
              [0.356, -0.356, 0.356, -0.356]])
LIMITS = np.array([80.0, 60.0, 100.0, 40.0])
WEIGHTS = np.array([1.0, 1.0, 3.0])


def make(limits=LIMITS, **config):
    return FaultAwareAllocation(VehicleConfig(), ThrusterAllocationConfig(list(limits)),
                                FaultAwareAllocationConfig(**config))


def allocate(allocation, force, k_hat):
    _, outputs = evaluate(allocation, {"generalized_force": force,
                                       "effectiveness_estimate": k_hat})
    return outputs["thrust_command"], outputs["unallocated_force"]


def test_healthy_inside_limits_equals_pseudo_inverse():
    allocation = make()
    force = np.array([30.0, -20.0, 5.0])
    u, unallocated = allocate(allocation, force, np.zeros(4))
    np.testing.assert_allclose(u, np.linalg.pinv(B) @ force, atol=1e-9)
    np.testing.assert_allclose(unallocated, force - B @ u, atol=1e-9)
    # The QP alone (no exact path) agrees to the effort term's size.
    u_qp, _ = allocation.problem.solve(force, np.zeros(4), use_qp_only=True)
    np.testing.assert_allclose(u_qp, u, atol=0.05)


@pytest.mark.parametrize("seed", range(5))
def test_respects_limits_and_unallocated_is_exact(seed):
    rng = np.random.default_rng(seed)
    allocation = make()
    force = rng.normal(0.0, 200.0, 3)
    k_hat = rng.uniform(0.0, 0.7, 4)
    u, unallocated = allocate(allocation, force, k_hat)
    assert np.all(np.abs(u) <= LIMITS + 1e-9)
    np.testing.assert_allclose(unallocated, force - B @ ((1 - k_hat) * u), atol=1e-6)


def brute_force_error(force, alive, limits, grid=161):
    """min over a grid of the alive thrusters' boxes of ||W (tau - B u)||, then refined by
    scipy's bounded least squares from the best grid point (independent of the QP)."""
    from scipy.optimize import lsq_linear
    A = WEIGHTS[:, None] * B[:, alive]
    result = lsq_linear(A, WEIGHTS * force, bounds=(-limits[alive], limits[alive]),
                        tol=1e-12, method="bvls")
    best = np.inf
    axes = [np.linspace(-limit, limit, 21) for limit in limits[alive]]
    for point in itertools.product(*axes):
        best = min(best, np.linalg.norm(WEIGHTS * force - A @ np.array(point)))
    assert np.linalg.norm(WEIGHTS * force - A @ result.x) <= best + 1e-9
    return np.linalg.norm(WEIGHTS * force - A @ result.x)


@pytest.mark.parametrize("dead", range(4))
def test_dead_thruster_gives_min_error_force_of_the_others(dead):
    allocation = make(effort_weight=1e-7)
    force = np.array([90.0, -60.0, 25.0])
    k_hat = np.zeros(4)
    k_hat[dead] = 1.0
    u, unallocated = allocate(allocation, force, k_hat)
    assert u[dead] == 0.0
    alive = np.arange(4) != dead
    best = brute_force_error(force, alive, LIMITS)
    error = np.linalg.norm(WEIGHTS * unallocated)
    assert error <= best + 1e-3 * max(1.0, best)
    np.testing.assert_allclose(unallocated, force - B[:, alive] @ u[alive], atol=1e-6)


def test_feedthrough_from_both_inputs():
    allocation = make()
    for output in ("thrust_command", "unallocated_force"):
        assert feedthrough(allocation, "generalized_force", output)
        assert feedthrough(allocation, "effectiveness_estimate", output)


@pytest.mark.parametrize("field, value", [("force_error_weights", [1.0, 0.0, 1.0]),
                                          ("effort_weight", 0.0),
                                          ("effort_weight", 1e-300),
                                          ("effort_weight", 1e308),
                                          ("force_error_weights", [1e308, 1.0, 1.0]),
                                          ("dead_effectiveness", 1.0)])
def test_bad_config_names_the_field(field, value):
    config = FaultAwareAllocationConfig(**{field: value})
    with pytest.raises(ValueError, match=f"FaultAwareAllocationConfig.{field}"):
        config.validate()


@pytest.mark.parametrize("seed", range(12))
def test_active_set_equals_clarabel(seed):
    # The exact active set (the default) and Drake's ClarabelSolver on the same QP: degraded,
    # dead and saturated cases (forces up to 300 N push several thrusters to their limits).
    rng = np.random.default_rng(100 + seed)
    force = rng.normal(0.0, 150.0, 3)
    k_hat = rng.uniform(0.0, 0.6, 4)
    if seed % 3 == 0:
        k_hat[seed % 4] = 1.0
    exact = make().problem
    clarabel = make(solver="clarabel").problem
    u_exact, A = exact.solve(force, k_hat, use_qp_only=True)
    u_clarabel, _ = clarabel.solve(force, k_hat, use_qp_only=True)

    def cost(u):  # The QP's objective, written out from its definition.
        return (np.sum((WEIGHTS * (force - A @ u)) ** 2)
                + FaultAwareAllocationConfig().effort_weight * np.sum(u ** 2))
    # The exact solution is never worse; Clarabel is within its tolerance of it.
    gap = cost(u_clarabel) - cost(u_exact)
    assert -1e-9 * cost(u_exact) <= gap <= 1e-4 * max(1.0, cost(u_exact))
    # u itself agrees except along the direction only the effort term weighs.
    np.testing.assert_allclose(u_exact, u_clarabel, atol=0.5)
    assert np.all(np.abs(u_exact) <= LIMITS)


def test_unknown_solver_is_rejected():
    with pytest.raises(ValueError, match="FaultAwareAllocationConfig.solver"):
        FaultAwareAllocationConfig(solver="osqp").validate()


def test_non_finite_force_names_tau_and_k_hat():
    with pytest.raises(RuntimeError, match="tau = .*nan.*k_hat"):
        make().problem.solve(np.array([np.nan, 0.0, 0.0]), np.zeros(4))


def test_one_vehicles_kept_svd_follows_the_estimate():
    # One problem solving a sequence of estimates (repeats keep A's SVD) gives, every time, what
    # a fresh problem gives: a decomposition kept past a change of the estimate would not.
    problem = make().problem
    force = np.array([20.0, -10.0, 5.0])
    sequence = [[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [0.3, 0.0, 0.0, 0.0],
                [0.3, 0.0, 0.0, 0.0], [0.0, 0.2, 0.0, 0.1], [0.0, 0.0, 0.0, 1.0],
                [0.0, 0.0, 0.0, 0.0]]
    previous = None
    for k_hat in sequence:
        u, _ = problem.solve(force, np.array(k_hat))
        np.testing.assert_array_equal(u, make().problem.solve(force, np.array(k_hat))[0])
        np.testing.assert_array_less(np.abs(u), LIMITS)  # the minimum-norm path
        if previous is not None and k_hat != previous[0]:
            assert not np.array_equal(u, previous[1])
        previous = (k_hat, u)
