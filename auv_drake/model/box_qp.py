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


class BoxQpError(RuntimeError):
    """Q is not positive definite, or the active-set iteration did not converge."""


def solve_box_qp(Q, b, lower, upper, max_iterations: int = MAX_ITERATIONS) -> np.ndarray:
    """The minimiser of 0.5 x^T Q x + b^T x over lower <= x <= upper (module doc). A variable
    with lower == upper is held there. Raises BoxQpError if Q is not positive definite or the
    iteration does not converge."""
    Q = np.asarray(Q, dtype=float)
    b = np.asarray(b, dtype=float)
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    try:
        np.linalg.cholesky(Q)
    except np.linalg.LinAlgError:
        raise BoxQpError(f"box-constrained QP: Q is not positive definite (eigenvalues "
                         f"{np.linalg.eigvalsh(0.5 * (Q + Q.T))})") from None
    pinned = lower >= upper
    x = np.clip(np.linalg.solve(Q, -b), lower, upper)
    held = pinned | (x <= lower) | (x >= upper)
    scale = np.abs(Q).max() * max(1.0, np.abs(x).max()) + np.abs(b).max()
    tolerance = 1e-12 * scale
    for _ in range(max_iterations):
        free = ~held
        target = x.copy()
        if free.any():
            rhs = -(b[free] + Q[np.ix_(free, held)] @ x[held])
            target[free] = np.linalg.solve(Q[np.ix_(free, free)], rhs)
        step = target - x
        # The largest step in [0, 1] that stays in the box, and the bound that stops it.
        with np.errstate(divide="ignore", invalid="ignore"):
            room = np.where(step > 0.0, (upper - x) / step,
                            np.where(step < 0.0, (lower - x) / step, np.inf))
        room[held] = np.inf
        blocking = int(np.argmin(room))
        if room[blocking] < 1.0:
            x = x + room[blocking] * step
            x[blocking] = upper[blocking] if step[blocking] > 0.0 else lower[blocking]
            held[blocking] = True
            continue
        x = target
        gradient = Q @ x + b
        at_upper = held & (x >= upper)
        # Positive where the KKT sign is wrong (moving into the box would lower the cost).
        wrong = np.where(at_upper, gradient, -gradient)
        wrong[~held | pinned] = 0.0
        release = int(np.argmax(wrong))
        if wrong[release] <= tolerance:
            return np.clip(x, lower, upper)
        held[release] = False
    raise BoxQpError(f"box-constrained QP: no convergence in {max_iterations} active-set "
                     f"iterations")
