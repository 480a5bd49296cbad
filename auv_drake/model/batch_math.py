"""Scalar-generic vector and matrix helpers for one vehicle or a batch of N (the vehicle math
of ``auv_drake.model.vehicle`` and the blocks use them).

Every helper takes one vehicle's vectors, shape (k,), or a batch of them, shape (N, k) (vehicles
along the leading axis; a heading psi is then shape (N,)). The one-vehicle path is the plain
``A @ x`` on (3,) arrays, unchanged, so that the scalar types (AutoDiffXd, Expression) and the
traced single run see the same operations; a batch is float and goes through numpy's vectorised
kernels (np.cos on arrays: pydrake.math.cos is scalar-only). A batch's per-vehicle 3x3 matrix
(J(psi), C(nu), D(nu)) is an :class:`EntryMatrix`, its entries (N,) arrays, so that
:func:`matvec` is each row's sum of products over the nonzero entries.
"""

import numpy as np
from pydrake.math import abs as drake_abs
from pydrake.math import cos, sin


def as_vector(value) -> np.ndarray:
    """The input as an array of vectors: a 1-D array of one vehicle's vector, or, for a batch
    (an array of 2 or more dimensions, vehicles along the leading axes), the array itself;
    AutoDiffXd/Expression entries are kept (object dtype)."""
    if isinstance(value, np.ndarray) and value.ndim == 1 and value.dtype != object:
        return value if value.dtype == float else value.astype(float)
    array = np.asarray(value)
    if array.ndim >= 2:
        return array if array.dtype == object else array.astype(float, copy=False)
    if array.dtype == object:
        return array.reshape(-1)
    return array.astype(float).reshape(-1)


def is_batch(value) -> bool:
    """Whether ``value`` is a batch's array (not one vehicle's scalar)."""
    return isinstance(value, np.ndarray) and value.ndim > 0


def components(vector):
    """The entries of a (k,) vector, or the columns (each (N,)) of an (N, k) batch."""
    if not isinstance(vector, np.ndarray) or vector.ndim <= 1:
        return tuple(vector)
    return tuple(vector[..., i] for i in range(vector.shape[-1]))


class EntryMatrix:
    """A batch of N (m, k) matrices held entry by entry: what :func:`matrix_of` gives for a
    batch. Each entry is an (N,) float array or a float shared by the vehicles (0.0 costs nothing
    in :func:`matvec`, which forms each row's sum of products from the nonzero entries: for these
    3x3 matrices a few (N,) operations instead of an (N, 3, 3) array and an einsum). Reads as the
    dense (N, m, k) array: ``shape``, ``[i]``, ``np.asarray``."""

    __slots__ = ("rows", "batch_shape")
    ndim = 3

    def __init__(self, rows, batch_shape):
        self.rows = rows
        self.batch_shape = batch_shape

    @property
    def shape(self):
        return self.batch_shape + (len(self.rows), len(self.rows[0]))

    def __array__(self, dtype=None, copy=None):
        result = np.zeros(self.shape)
        for i, row in enumerate(self.rows):
            for j, value in enumerate(row):
                result[..., i, j] = value
        return result if dtype is None else result.astype(dtype)

    def __getitem__(self, index):
        return np.asarray(self)[index]

    def __neg__(self):
        return EntryMatrix([[-value for value in row] for row in self.rows], self.batch_shape)

    def __matmul__(self, other):
        return ProductMatrix(self, np.asarray(other, dtype=float))

    def transpose(self) -> "EntryMatrix":
        return EntryMatrix([list(column) for column in zip(*self.rows)], self.batch_shape)

    def matvec(self, vector) -> np.ndarray:
        columns = [vector[..., j] for j in range(vector.shape[-1])]
        result = np.empty(vector.shape[:-1] + (len(self.rows),))
        for i, row in enumerate(self.rows):
            total = None
            for value, column in zip(row, columns):
                if isinstance(value, np.ndarray):
                    term = value * column
                elif value == 0.0:
                    continue
                else:
                    term = column if value == 1.0 else value * column
                total = term if total is None else total + term
            result[..., i] = 0.0 if total is None else total
        return result


class ProductMatrix:
    """``left @ right`` for an :class:`EntryMatrix` batch ``left`` (N, m, k) and one (k, p) float
    matrix ``right``, kept as its factors: :func:`matvec` applies ``right`` to the (N, p)
    vectors, then ``left``. Reads as the dense (N, m, p) array, like EntryMatrix."""

    __slots__ = ("left", "right")
    ndim = 3

    def __init__(self, left: EntryMatrix, right: np.ndarray):
        self.left, self.right = left, right

    @property
    def shape(self):
        return self.left.batch_shape + (len(self.left.rows), self.right.shape[1])

    def __array__(self, dtype=None, copy=None):
        result = np.asarray(self.left) @ self.right
        return result if dtype is None else result.astype(dtype)

    def __getitem__(self, index):
        return np.asarray(self)[index]

    def matvec(self, vector) -> np.ndarray:
        return self.left.matvec(vector @ self.right.T)


def matvec(matrix, vector):
    """``matrix @ vector`` over a batch: a (m, k) or (N, m, k) matrix (an ndarray, or the
    :class:`EntryMatrix` / :class:`ProductMatrix` of a batch) times a (k,) or (N, k) vector (one
    vehicle: exactly ``matrix @ vector``)."""
    if matrix.ndim == 2:
        return matrix @ vector if vector.ndim == 1 else vector @ matrix.T
    if isinstance(matrix, (EntryMatrix, ProductMatrix)):
        return matrix.matvec(vector)
    return np.einsum("...ij,...j->...i", matrix, vector)


def transpose(matrix):
    """The transpose of a (m, k) matrix, or of each matrix of an (N, m, k) batch."""
    if isinstance(matrix, EntryMatrix):
        return matrix.transpose()
    return matrix.T if matrix.ndim == 2 else np.swapaxes(matrix, -1, -2)


def matrix_of(rows, like):
    """A matrix from rows of entries computed from ``like`` (a heading, a velocity component):
    ``np.array(rows)`` when ``like`` is one vehicle's scalar (any scalar type), else an
    :class:`EntryMatrix` of the (N, m, k) float batch, ``like`` being an (N,) array and the
    entries (N,) arrays or floats."""
    if not is_batch(like):
        return np.array(rows)
    return EntryMatrix(rows, like.shape)


def vector_of(entries):
    """The vector of ``entries`` (one vehicle's scalars, any scalar type: shape (k,)), or the
    (N, k) batch of (N,) arrays (a float shared by the vehicles is broadcast)."""
    batches = [value for value in entries if is_batch(value)]
    if not batches:
        return np.array(entries)
    shape = batches[0].shape
    if any(value.shape != shape for value in batches):
        shape = np.broadcast_shapes(*(value.shape for value in batches))
    vector = np.empty(shape + (len(entries),), dtype=np.result_type(*batches, float))
    for i, value in enumerate(entries):  # column by column: copies, as np.stack would make
        vector[..., i] = value
    return vector


def entry(vector, i):
    """Entry i of a (k,) vector (a scalar), or column i, shape (N,), of an (N, k) batch."""
    return vector[i] if vector.ndim == 1 else vector[..., i]


def cos_of(angle):
    """cos of one heading (any scalar type) or of an (N,) batch."""
    return np.cos(angle) if is_batch(angle) else cos(angle)


def sin_of(angle):
    """sin of one heading (any scalar type) or of an (N,) batch."""
    return np.sin(angle) if is_batch(angle) else sin(angle)


def abs_of(value):
    """|value| of one scalar (any scalar type) or of an (N,) batch."""
    return np.abs(value) if is_batch(value) else drake_abs(value)
