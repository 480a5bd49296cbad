"""The thruster-effectiveness estimator's filter math (``auv_drake.blocks.thruster_effectiveness``
gives the estimator): a box-projected Kalman measurement update and the single-fault hypotheses'
likelihood ratio, for one vehicle or a stack of them (a leading vehicle axis)."""

import functools

import numpy as np

from auv_drake.model.rows import matvec_rows, transpose_rows


def kalman_update(x, covariance, measurement_matrix, measurement, noise_covariance, lower,
                  upper, prediction=None):
    """One measurement update of a Kalman filter, then the estimate projected onto the box
    ``[lower, upper]`` (the projection keeps every estimate in range whatever the data).
    Returns (x, covariance, innovation, innovation covariance S). Broadcasts over a leading
    axis of vehicles (x (N, n), covariance (N, n, n), H (N, m, n), measurement (N, m)).
    ``prediction``: (innovation, H P, S) of these x and P if the caller has them."""
    H = measurement_matrix
    if prediction is None:
        innovation = measurement - matvec_rows(H, x)
        HP = H @ covariance
        S = HP @ transpose_rows(H) + noise_covariance
    else:
        innovation, HP, S = prediction
    gain = transpose_rows(np.linalg.solve(S, HP))
    x = np.clip(x + matvec_rows(gain, innovation), lower, upper)
    # Joseph form: stays symmetric and positive semi-definite.
    A = _identity(x.shape[-1]) - gain @ H
    covariance = A @ covariance @ transpose_rows(A) + gain @ noise_covariance @ transpose_rows(gain)
    return x, covariance, innovation, S


@functools.lru_cache(maxsize=None)
def _identity(n):
    """The n x n identity (read-only: shared by the calls)."""
    identity = np.eye(n)
    identity.flags.writeable = False
    return identity


def single_fault_hypotheses(a, b, k_hat):
    """Generalised likelihood ratio of "thruster j's loss jumped by delta_j" from the
    sums a_j = sum s_j^T S^-1 r, b_j = sum s_j^T S^-1 s_j: delta_j = a_j / b_j, clipped so that
    k_hat_j + delta_j stays in [0, 1], and ell_j = 2 a_j delta_j - b_j delta_j^2 (the exact gain
    of the constrained scalar least squares). Returns (delta, ell)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    safe = np.where(b > 0.0, b, 1.0)
    delta = np.where(b > 0.0, np.clip(a / safe, -np.asarray(k_hat), 1.0 - np.asarray(k_hat)),
                     0.0)
    return delta, 2.0 * a * delta - b * delta ** 2
