"""The batch's fast box-constrained QP (``box_qp.solve_box_qp_batch``: the active set's iteration
on all rows at once, the enumeration for the rows not stopped within its cap) gives
:func:`solve_box_qp`'s answer row by row, and the batch allocation built on it the single
allocation's."""

import numpy as np
import pytest

from auv_drake.blocks.allocation import ThrusterAllocationConfig
from auv_drake.blocks.fault_aware_allocation import FaultAwareAllocation, FaultAwareAllocationConfig
from auv_drake.model.box_qp import (BoxQpError, solve_box_qp, solve_box_qp_batch,
                                    solve_box_qp_enumerated)
from auv_drake.model.vehicle import VehicleConfig


def random_qps(rng, M, n=4, coupling=1.0):
    root = rng.normal(size=(M, n, n))
    Q = coupling * root @ np.swapaxes(root, 1, 2) + 1e-3 * np.eye(n)
    b = 10.0 * rng.normal(size=(M, n))
    upper = rng.uniform(0.1, 2.0, size=(M, n))
    upper[rng.uniform(size=(M, n)) < 0.1] = 0.0  # pinned (a dead thruster)
    return Q, b, -upper, upper


def iterations(Q, b, lower, upper):
    """How many iterations solve_box_qp needs (1 when its first point's bounds are the answer's)."""
    for k in range(1, 50):
        try:
            solve_box_qp(Q, b, lower, upper, max_iterations=k)
            return k
        except BoxQpError:
            pass
    raise AssertionError("no convergence")


def assert_rows_are_the_active_sets(x, found, Q, b, lower, upper, rtol=1e-12, atol=1e-12):
    assert found.all()
    for i in range(len(b)):
        np.testing.assert_allclose(x[i], solve_box_qp(Q[i], b[i], lower[i], upper[i]),
                                   rtol=rtol, atol=atol, err_msg=f"row {i}")


@pytest.mark.parametrize("max_iterations", [8, 1, 0])
def test_batch_box_qp_equals_the_active_set(max_iterations):
    """Random QPs, several needing more than one iteration; with a cap of 1 or 0 iterations the
    rows not stopped go to the enumeration (the same answers)."""
    rng = np.random.default_rng(17)
    Q, b, lower, upper = random_qps(rng, 300)
    counts = [iterations(Q[i], b[i], lower[i], upper[i]) for i in range(len(b))]
    assert max(counts) >= 3 and sum(k > 1 for k in counts) > 20  # the iteration is exercised
    x, found = solve_box_qp_batch(Q, b, lower, upper, max_iterations=max_iterations)
    assert_rows_are_the_active_sets(x, found, Q, b, lower, upper)
    x_enumerated, found_enumerated = solve_box_qp_enumerated(Q, b, lower, upper)
    assert found_enumerated.all()
    np.testing.assert_allclose(x, x_enumerated, rtol=1e-12, atol=1e-12)


def test_batch_box_qp_degenerate_and_tied_rows():
    """A minimiser exactly on a bound (zero multiplier: free and held both stop), two bounds
    hit at the same step, two equally wrong multipliers, every variable pinned, infinite
    bounds, all variables saturated: each row is the active set's."""
    n = 4
    I = np.eye(n)
    upper = np.ones(n)
    cases = [
        (I, -upper),                              # unconstrained minimiser on the upper bound
        (I, -np.array([1.0, 1.0, 0.5, -1.0])),    # on the bounds, both signs
        (2 * I, -np.array([6.0, 6.0, 6.0, 6.0])),  # all four blocked at once (tie)
        (I + 0.5 * (np.ones((n, n)) - I), -np.array([3.0, 3.0, 0.0, 0.0])),  # symmetric pair
        (I + 0.9 * (np.ones((n, n)) - I), np.array([-5.0, 5.0, -5.0, 5.0])),  # saturated, coupled
        (I, np.full(n, 1e3)),                      # all at the lower bound
    ]
    Q = np.array([c[0] for c in cases])
    b = np.array([c[1] for c in cases])
    lower, high = -np.ones((len(cases), n)), np.ones((len(cases), n))
    Q = np.concatenate([Q, [I + 0.3 * (np.ones((n, n)) - I)] * 2])
    b = np.concatenate([b, [[1.0, -2.0, 3.0, -4.0]] * 2])
    lower = np.concatenate([lower, [np.zeros(n), [-np.inf, -1.0, -np.inf, 0.0]]])
    high = np.concatenate([high, [np.zeros(n), [np.inf, 1.0, np.inf, 0.0]]])  # pinned; infinite
    for max_iterations in (8, 0):
        x, found = solve_box_qp_batch(Q, b, lower, high, max_iterations=max_iterations)
        assert_rows_are_the_active_sets(x, found, Q, b, lower, high)
    np.testing.assert_array_equal(x[6], np.zeros(n))
    np.testing.assert_array_equal(x[5], -np.ones(n))


def test_batch_box_qp_leaves_unusable_rows_to_the_active_set():
    rng = np.random.default_rng(2)
    Q, b, lower, upper = random_qps(rng, 8)
    Q[1] = -np.eye(4)                       # not positive definite
    b[2, 0] = np.nan                        # non-finite
    lower[3, 1], upper[3, 1] = 1.0, -1.0    # crossed bounds
    Q[4, 0, 1] += 1e-3                      # not symmetric
    x, found = solve_box_qp_batch(Q, b, lower, upper)
    assert found.tolist() == [True, False, False, False, False, True, True, True]
    assert np.all(np.isnan(x[1:5]))
    for i in range(1, 5):
        with pytest.raises(BoxQpError):
            solve_box_qp(Q[i], b[i], lower[i], upper[i])
    assert_rows_are_the_active_sets(x[[0, 5, 6, 7]], found[[0, 5, 6, 7]], Q[[0, 5, 6, 7]],
                                    b[[0, 5, 6, 7]], lower[[0, 5, 6, 7]], upper[[0, 5, 6, 7]])
    x_none, found_none = solve_box_qp_batch(Q[1:3], b[1:3], lower[1:3], upper[1:3])
    assert not found_none.any() and np.all(np.isnan(x_none))


def test_batch_allocation_saturated_dead_and_unsaturated_rows_are_the_single_allocations():
    """Rows of one batch: small forces (no QP), every thruster saturated, dead thrusters
    (k_hat = 1, effectiveness 0: pinned at 0), all four dead, three dead (rank-deficient),
    partial losses near the dead threshold, and exact repeats of a row."""
    vehicle, limits = VehicleConfig(), ThrusterAllocationConfig()
    rng = np.random.default_rng(23)
    N = 240
    force = rng.normal(size=(N, 3)) * np.array([60.0, 60.0, 20.0])
    force *= rng.choice([0.2, 1.0, 5.0, 50.0], size=(N, 1))
    k_hat = np.zeros((N, 4))
    k_hat[40:80, 1] = 1.0                                   # thruster 2 dead
    k_hat[80:100] = 1.0                                     # all dead
    k_hat[100:120, :3] = 1.0                                # one left
    k_hat[120:160] = rng.choice([0.0, 0.6, 0.65, 0.66, 0.9], size=(40, 4))  # near the threshold
    k_hat[160:200, 2] = rng.uniform(0.0, 1.0, 40)
    force[200:220] = 1e4 * np.sign(rng.normal(size=(20, 3)))  # far beyond: all saturated
    force[220:] = force[200]                                 # repeats
    k_hat[220:] = k_hat[200]
    batch = FaultAwareAllocation(vehicle, limits, FaultAwareAllocationConfig(), batch_size=N)
    context = batch.CreateDefaultContext()
    batch.generalized_force_input_port.FixValue(context, force.ravel())
    batch.effectiveness_estimate_input_port.FixValue(context, k_hat.ravel())
    u = batch.thrust_command_output_port.Eval(context).reshape(N, 4)
    problem = batch.problem
    limit = np.asarray(limits.thrust_limits)
    saturated = np.zeros(N, dtype=bool)
    for i in range(N):
        u_i, _ = problem.solve(force[i], k_hat[i])
        np.testing.assert_allclose(u[i], u_i, rtol=1e-12, atol=1e-12, err_msg=f"row {i}")
        saturated[i] = np.all(np.isclose(np.abs(u_i), limit) | (u_i == 0.0))
    np.testing.assert_array_equal(u[80:100], 0.0)
    np.testing.assert_array_equal(u[40:80, 1], 0.0)
    assert saturated[200:220].all() and not saturated[:40].all()
    np.testing.assert_array_equal(u[220:], np.tile(u[200], (20, 1)))
