"""Batch blocks: one Drake system carries N vehicles of the closed loop.

Each block here evaluates N vehicles in one call. Its ports and states are the N vehicles'
vectors stacked (vehicle i's k-vector at entries ``[i k, (i + 1) k)``), reshaped to (N, k) inside;
the math is the single-vehicle block's own, called on the (N, k) arrays (the model functions of
``auv_drake.model`` and the blocks' math methods broadcast over a leading axis of vehicles), so
there is no second copy of any equation. Per-vehicle numbers that differ within a batch (seeds,
the current, the fault schedule, the initial pose) are arrays or per-vehicle lists; the rest
(vehicle, gains, limits) is shared.

Blocks with state also read ``active`` (N; 1 running, 0 frozen): a vehicle whose flag is 0 has
zero state derivatives and holds its discrete state, so a diverged vehicle stops where it was
without slowing the others (``auv_drake.simulation.batch`` sets the flag).

Batch blocks are float only (no scalar conversion): the single run keeps the scalar-generic
blocks, traced to C++; a batch is the campaign's path.
"""

from auv_drake.blocks.stacked import batch_rows, check_batch_size, frozen  # noqa: F401
