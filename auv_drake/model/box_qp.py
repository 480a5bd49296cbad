"""An exact primal active-set solver for small box-constrained convex QPs.

    min_x 0.5 x^T Q x + b^T x    subject to  lower <= x <= upper,    Q symmetric positive definite

The fault-aware allocation solves one with 4 variables every controller sample. For so few
variables an active-set method is exact (it ends at a point that satisfies the KKT conditions to
rounding, the unique minimiser of a strictly convex QP) and costs a few 4x4 solves, where a
general conic solver (Clarabel) stops at its own tolerance after an interior-point run; the tests
compare the two and a brute-force solve.

The method (Nocedal and Wright, *Numerical Optimization*, 2nd ed., Algorithm 16.3, specialised to
bounds): start from the clipped unconstrained minimiser (feasible); the working set is the
variables held at a bound. Each iteration minimises over the free variables with the held ones
fixed; if that point leaves the box, step to the first bound hit and hold that variable; else, if
every held variable's multiplier has the right sign (at an upper bound the gradient is <= 0, at a
lower bound >= 0), stop; otherwise release the held variable whose multiplier is most wrong.
Each step strictly decreases the cost or adds a bound, so no working set repeats.
"""

import itertools

import numpy as np

#: Iterations before giving up (each one adds or releases one bound; 4 variables need a few).
MAX_ITERATIONS = 100


class BoxQpError(ValueError):
    """Unusable data (shapes, non-finite values, crossed bounds, Q not symmetric positive
    definite), or an active-set iteration that did not converge."""


def solve_box_qp(Q, b, lower, upper, max_iterations: int = MAX_ITERATIONS) -> np.ndarray:
    """The minimiser of 0.5 x^T Q x + b^T x over lower <= x <= upper (module doc). A variable
    with lower == upper is held there; bounds may be infinite. Raises BoxQpError for mismatched
    shapes, a non-finite Q or b, lower > upper or a NaN bound, a Q that is not symmetric
    positive definite, or an iteration that does not converge."""
    Q = np.asarray(Q, dtype=float)
    b = np.asarray(b, dtype=float)
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    n = len(b)
    if b.ndim != 1 or Q.shape != (n, n) or lower.shape != (n,) or upper.shape != (n,) or n == 0:
        raise BoxQpError(f"box-constrained QP: Q must be n x n and b, lower, upper of length n "
                         f">= 1, got Q {Q.shape}, b {b.shape}, lower {lower.shape}, upper "
                         f"{upper.shape}")
    if not (np.all(np.isfinite(Q)) and np.all(np.isfinite(b))):
        raise BoxQpError(f"box-constrained QP: non-finite Q or b (b = {b})")
    if np.any(np.isnan(lower)) or np.any(np.isnan(upper)) or np.any(lower > upper):
        raise BoxQpError(f"box-constrained QP: bounds must satisfy lower <= upper, got lower "
                         f"{lower}, upper {upper}")
    if not np.allclose(Q, Q.T, rtol=1e-12, atol=0.0):
        raise BoxQpError("box-constrained QP: Q is not symmetric")
    try:
        np.linalg.cholesky(Q)
    except np.linalg.LinAlgError:
        raise BoxQpError(f"box-constrained QP: Q is not positive definite (eigenvalues "
                         f"{np.linalg.eigvalsh(0.5 * (Q + Q.T))})") from None
    low, high = lower.tolist(), upper.tolist()
    pinned = [low[i] >= high[i] for i in range(n)]
    x = np.clip(np.linalg.solve(Q, -b), lower, upper)
    held = [pinned[i] or x[i] <= low[i] or x[i] >= high[i] for i in range(n)]
    scale = np.abs(Q).max() * max(1.0, np.abs(x).max()) + np.abs(b).max()
    tolerance = 1e-12 * scale
    for _ in range(max_iterations):
        free = [i for i in range(n) if not held[i]]
        fixed = [i for i in range(n) if held[i]]
        target = x.copy()
        if free:
            rhs = -(b[free] + Q[np.ix_(free, fixed)] @ x[fixed])
            target[free] = np.linalg.solve(Q[np.ix_(free, free)], rhs)
        # The largest step in [0, 1] that stays in the box, and the bound that stops it.
        fraction, blocking = 1.0, -1
        for i in free:
            step = target[i] - x[i]
            if step > 0.0 and target[i] > high[i]:
                room = (high[i] - x[i]) / step
            elif step < 0.0 and target[i] < low[i]:
                room = (low[i] - x[i]) / step
            else:
                continue
            if room < fraction:
                fraction, blocking = room, i
        if blocking >= 0:
            x = x + fraction * (target - x)
            x[blocking] = high[blocking] if target[blocking] > x[blocking] else low[blocking]
            held[blocking] = True
            continue
        x = target
        gradient = (Q @ x + b).tolist()
        # The held variable whose multiplier has the wrong sign by most (moving it into the
        # box would lower the cost): at an upper bound a gradient > 0, at a lower one < 0.
        release, worst = -1, tolerance
        for i in fixed:
            if pinned[i]:
                continue
            wrong = gradient[i] if x[i] >= high[i] else -gradient[i]
            if wrong > worst:
                release, worst = i, wrong
        if release < 0:
            return np.clip(x, lower, upper)
        held[release] = False
    raise BoxQpError(f"box-constrained QP: no convergence in {max_iterations} active-set "
                     f"iterations")


def solve_box_qp_enumerated(Q, b, lower, upper):
    """:func:`solve_box_qp` for M problems at once, (M, n, n) Q, (M, n) b, lower and upper, by
    enumerating the working sets (each variable free, or held at its lower or upper bound: 3^n
    sets, 81 for the allocation's 4 thrusters), each solved for all M rows in one stacked solve,
    fewest held first. A row takes the first set whose free solution lies in the box and whose
    held variables' multipliers have the right sign within :func:`solve_box_qp`'s tolerance:
    the conditions at which the active set stops, so for a strictly convex QP it is the same
    working set and the same reduced solve (to rounding where several sets meet them, a
    degenerate case). Returns (x (M, n), found (M,)); a row no set serves (non-finite data, Q
    not positive definite) has found False and NaN x: give it to :func:`solve_box_qp`, which
    names the problem."""
    Q = np.asarray(Q, dtype=float)
    b = np.asarray(b, dtype=float)
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    M, n = b.shape
    x_found = np.full((M, n), np.nan)
    found = np.zeros(M, dtype=bool)
    with np.errstate(all="ignore"):
        usable = np.all(np.isfinite(Q), axis=(1, 2)) & np.all(np.isfinite(b), axis=1)
        usable &= ~np.any(np.isnan(lower) | np.isnan(upper) | (lower > upper), axis=1)
        if not usable.any():
            return x_found, found
        # Symmetric positive definite, as solve_box_qp requires (else it names the problem).
        symmetric = np.all(np.abs(Q - np.swapaxes(Q, 1, 2)) <= 1e-12 * np.abs(Q), axis=(1, 2))
        usable &= symmetric
        usable[usable] &= np.linalg.eigvalsh(Q[usable]).min(axis=1) > 0.0
        Q = np.where(usable[:, None, None], Q, np.eye(n))  # the others are not solved
        b = np.where(usable[:, None], b, 0.0)
        pinned = lower >= upper
        # solve_box_qp's tolerance on a multiplier's sign, from its first clipped point.
        try:
            start = np.clip(np.linalg.solve(Q, -b[..., None])[..., 0], lower, upper)
        except np.linalg.LinAlgError:
            return x_found, found
        tolerance = 1e-12 * (np.abs(Q).max(axis=(1, 2))
                             * np.maximum(1.0, np.abs(start).max(axis=1)) + np.abs(b).max(axis=1))
        for held_count in range(n + 1):
            for held_set in itertools.combinations(range(n), held_count):
                if found[usable].all():
                    return x_found, found
                held = np.zeros(n, dtype=bool)
                held[list(held_set)] = True
                free = ~held
                # A pinned variable is always held (at its one value, "upper").
                rows = usable & ~found & ~np.any(pinned & free, axis=1)
                for at_upper in itertools.product((False, True), repeat=held_count):
                    candidates = np.flatnonzero(rows & ~found)
                    if not candidates.size:
                        break
                    at_upper = np.array(at_upper, dtype=bool)
                    low, high = lower[candidates], upper[candidates]
                    x = np.zeros((candidates.size, n))
                    held_at_upper = np.zeros((candidates.size, n), dtype=bool)
                    held_at_upper[:, held] = at_upper
                    x[:, held] = np.where(held_at_upper[:, held], high[:, held], low[:, held])
                    q = Q[candidates]
                    if free.any():
                        rhs = -(b[candidates][:, free] + (q[:, free][:, :, held]
                                                          @ x[:, held][..., None])[..., 0])
                        try:
                            x[:, free] = np.linalg.solve(q[:, free][:, :, free],
                                                         rhs[..., None])[..., 0]
                        except np.linalg.LinAlgError:
                            continue
                    inside = np.all((x[:, free] >= low[:, free]) & (x[:, free] <= high[:, free]),
                                    axis=1)
                    gradient = (q @ x[..., None])[..., 0] + b[candidates]
                    wrong = np.where(held_at_upper, gradient, -gradient)
                    wrong = np.where(held & ~pinned[candidates], wrong, -np.inf)
                    kkt = np.all(wrong <= tolerance[candidates][:, None], axis=1)
                    accept = inside & kkt
                    x_found[candidates[accept]] = np.clip(x[accept], low[accept], high[accept])
                    found[candidates[accept]] = True
    return x_found, found
