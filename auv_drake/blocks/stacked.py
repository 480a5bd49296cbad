"""N vehicles in one block: the conventions every block follows for N >= 1 vehicles.

A block built for ``batch_size`` N carries N vehicles of the closed loop. Its ports and states
are the N vehicles' vectors stacked (vehicle i's k-vector at entries ``[i k, (i + 1) k)``),
reshaped to (N, k) inside; the math is one copy, called on one vehicle's (k,) arrays when N = 1
(so the single run's arithmetic, and its scalar conversion to AutoDiffXd and Expression for
``Linearize`` and tracing, are those of a one-vehicle block) and on (N, k) arrays otherwise (the
model functions of ``auv_drake.model`` broadcast over a leading axis of vehicles). Per-vehicle
numbers that differ within a batch (seeds, the current, the fault schedule, the initial pose)
are arrays or per-vehicle lists; the rest (vehicle, gains, limits) is shared.

Blocks with state also read ``active`` (N; 1 running, 0 frozen) when N > 1: a vehicle whose flag
is 0 has zero state derivatives and holds its discrete state, so a diverged vehicle stops where
it was without slowing the others (``auv_drake.simulation.batch`` sets the flag).
"""

import numpy as np

from auv_drake.model.validation import check_integer


def batch_rows(vector, batch_size: int) -> np.ndarray:
    """A stacked port value (N k,) as an (N, k) array (a view when possible)."""
    return np.asarray(vector).reshape(batch_size, -1)


def check_batch_size(batch_size) -> int:
    """``batch_size`` as an int >= 1 (ValueError otherwise)."""
    return check_integer("batch_size", batch_size, 1)


def frozen(derivatives: np.ndarray, active: np.ndarray) -> np.ndarray:
    """(N, k) state derivatives with the rows of frozen vehicles (``active`` 0) and any
    non-finite entry set to zero."""
    if active.min() > 0.5 and np.isfinite(derivatives).all():
        return derivatives
    keep = (active > 0.5)[:, None] & np.isfinite(derivatives)
    return np.where(keep, derivatives, 0.0)
