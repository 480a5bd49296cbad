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
