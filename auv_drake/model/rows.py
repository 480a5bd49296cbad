"""Small linear algebra on one vehicle's arrays or row by row on a batch (leading vehicle axis),
and per-vehicle selections on one vehicle's scalars or a batch's (N,) arrays.

Each function on one vehicle's (k,) vector runs exactly the numpy call it names (so a block's
single-run arithmetic is unchanged); on an (N, k) batch it makes the same call on each row's
(1, k) / (k, 1) matrices through numpy's stacked matmul and solve, which hand every row to the
same BLAS / LAPACK routine as the one-vehicle call.
"""

import numpy as np


def matvec_rows(matrix, vector):
    """``matrix @ vector`` for one vehicle (a (k,) vector), or row by row for a batch ((N, k)
    vectors, a (m, k) or (N, m, k) matrix)."""
    if vector.ndim == 1:
        return matrix @ vector
    return (matrix @ vector[..., None])[..., 0]


def vecmat_rows(vector, matrix):
    """``vector @ matrix`` for one vehicle, or row by row for a batch."""
    if vector.ndim == 1:
        return vector @ matrix
    return (vector[..., None, :] @ matrix)[..., 0, :]


def dot_rows(a, b):
    """``a @ b`` of two (k,) vectors, or of each row pair of two (N, k) batches ((N,))."""
    if a.ndim == 1:
        return a @ b
    return (a[..., None, :] @ b[..., :, None])[..., 0, 0]


def solve_rows(matrix, vector):
    """``np.linalg.solve(matrix, vector)`` for a (k,) right-hand side, or for each row of an
    (N, k) batch with (N, k, k) matrices."""
    if vector.ndim == 1:
        return np.linalg.solve(matrix, vector)
    return np.linalg.solve(matrix, vector[..., None])[..., 0]


def transpose_rows(matrix):
    """The transpose of a (m, k) matrix, or of each matrix of an (N, m, k) batch."""
    return matrix.T if matrix.ndim == 2 else np.swapaxes(matrix, -1, -2)


def trailing_axis(value):
    """``value`` with a trailing axis of 1 (a scalar becomes an array of one), to broadcast a
    per-vehicle scalar against its vectors."""
    return np.asarray(value)[..., None]


# -- per-vehicle values: a scalar for one vehicle (Python bool, int, float: scalar work), an (N,)
# array for N. Both forms give the same per-vehicle result (thruster_effectiveness passes one
# vehicle without the vehicle axis).

def any_vehicle(values) -> bool:
    """Whether any vehicle's value is true (non-zero)."""
    return bool(values.any()) if isinstance(values, np.ndarray) else bool(values)


def all_vehicles(values) -> bool:
    """Whether every vehicle's value is true (non-zero)."""
    return bool(values.all()) if isinstance(values, np.ndarray) else bool(values)


def where_rows(condition, if_true, if_false):
    """Per vehicle ``if_true`` where ``condition`` holds, else ``if_false``, the condition a
    vehicle's scalar (one of the two objects itself) or an (N,) array broadcast over the
    trailing axes of the values (vectors (N, k), matrices (N, m, k))."""
    if not isinstance(condition, np.ndarray):
        return if_true if condition else if_false
    extra = max(np.ndim(if_true), np.ndim(if_false)) - condition.ndim
    return np.where(condition.reshape(condition.shape + (1,) * extra), if_true, if_false)
