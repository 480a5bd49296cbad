"""The EKF's nominal ODIN model in compiled float kernels: f(x, thrust), F = df/dx, the RK4
prediction with its covariance, the Joseph-form correction, the loss projection, the
augmented states' disturbance force and the output's Euler extrapolation, for one vehicle and,
row by row through the same kernel, for a stack.

The kinematics, the relative velocity and the hydrodynamic force are the plant's own closed
forms, ``auv_drake.model.vehicle``'s :func:`~auv_drake.model.vehicle.kinematics`,
:func:`~auv_drake.model.vehicle.relative_velocity_terms` and
:func:`~auv_drake.model.vehicle.diagonal_hydrodynamic_force`, compiled here (the filter's current
does not rotate: r_r = r); ``auv_drake.model.ekf_model.NominalOdinModel`` calls the same
functions on numpy arrays for its force outputs, so each equation has one source. The kernels
are compiled by numba on their first call and cached on disk (``cache=True``): a later process
loads the machine code. Numba keys each cached kernel on its own file alone, and the kernels
inline the vehicle's closed forms: :func:`drop_stale_kernels` (run at import) drops the cached
kernels when ``auv_drake/model/vehicle.py`` has changed since they were compiled (and
``ekf_history`` runs it for the files its update's kernels inline).

Layout of the model's constants (``NominalOdinModel``): ``hydro`` = the vehicle's
``hydrodynamic_parameters`` [m, X_a, Y_a, X_u, X_uu, Y_v, Y_vv, N_r, N_rr] (mass, added masses
as the vehicle gives them, linear and quadratic drag), ``mass_inverse`` (3, 3),
``thruster_matrix`` (3, k); ``layout`` = [current start, disturbance start, loss start] (-1 for
an absent group); ``reversion`` = [mu, mean_x, mean_y].
"""

import hashlib
import math
import os

import numpy as np
from numba import njit

from auv_drake.model import vehicle as vehicle_model
from auv_drake.model.vehicle import (
    ADDED_SURGE, ADDED_SWAY, LINEAR_SURGE, LINEAR_SWAY, LINEAR_YAW, MASS, QUADRATIC_SURGE,
    QUADRATIC_SWAY, QUADRATIC_YAW, diagonal_hydrodynamic_force, kinematics,
    relative_velocity_terms)

#: Every kernel compiled here (numba dispatchers), in definition order.
KERNELS = []


def compile_kernel(function):
    """``function`` compiled once, cached on disk; float division by zero gives inf (numpy's
    rule), not an error."""
    return njit(cache=True, error_model="numpy")(function)


def _compiled(function):
    kernel = compile_kernel(function)
    KERNELS.append(kernel)
    return kernel


#: The vehicle's closed forms, compiled (the functions themselves: ``.py_func``).
_kinematics = _compiled(kinematics)
_relative_velocity_terms = _compiled(relative_velocity_terms)
_hydrodynamic_force = _compiled(diagonal_hydrodynamic_force)


@_compiled
def _relative(x, layout):
    c, s = math.cos(x[2]), math.sin(x[2])
    current = layout[0]
    if current < 0:
        return c, s, x[3], x[4], 0.0, 0.0
    u_r, v_r, along, across = _relative_velocity_terms(c, s, x[3], x[4], x[current],
                                                       x[current + 1])
    return c, s, u_r, v_r, along, across


@_compiled
def derivatives_into(x, thrust, hydro, mass_inverse, thruster_matrix, layout, reversion, out):
    """out = f(x, thrust), one vehicle (out (n,), written whole)."""
    c, s, u_r, v_r, _, _ = _relative(x, layout)
    u, v, r = x[3], x[4], x[5]
    out[:] = 0.0
    out[0], out[1], out[2] = _kinematics(c, s, u, v, r)
    h0, h1, h2 = _hydrodynamic_force(hydro, u, v, r, u_r, v_r, r)
    force = np.empty(3)
    force[0], force[1], force[2] = h0, h1, h2
    loss, k = layout[2], thruster_matrix.shape[1]
    for i in range(3):  # B (I - K) thrust + hydro
        total = 0.0
        for j in range(k):
            delivered = thrust[j] if loss < 0 else (1.0 - x[loss + j]) * thrust[j]
            total += thruster_matrix[i, j] * delivered
        force[i] = total + force[i]
    disturbance = layout[1]
    for i in range(3):
        total = 0.0
        for j in range(3):
            total += mass_inverse[i, j] * force[j]
        out[3 + i] = total if disturbance < 0 else total + x[disturbance + i]
    current = layout[0]
    if current >= 0 and reversion[0] != 0.0:
        for j in range(2):
            out[current + j] = -reversion[0] * (x[current + j] - reversion[1 + j])


@_compiled
def jacobian_into(x, thrust, hydro, mass_inverse, thruster_matrix, layout, reversion, out):
    """out = F = df/dx at (x, thrust), one vehicle (out (n, n), written whole): the thrust
    enters linearly (the loss columns -M^-1 B diag(thrust)); the position columns are zero; the
    quadratic drag's d(|a| a)/da = 2 |a|."""
    m, Xa, Ya = hydro[MASS], hydro[ADDED_SURGE], hydro[ADDED_SWAY]
    c, s, u_r, v_r, along, across = _relative(x, layout)
    u, v, r = x[3], x[4], x[5]
    n = x.shape[0]
    out[:, :] = 0.0
    out[0, 2] = -s * u - c * v
    out[1, 2] = c * u - s * v
    out[0, 3], out[0, 4] = c, -s
    out[1, 3], out[1, 4] = s, c
    out[2, 5] = 1.0
    # d hydro / d (u_r, v_r, r) at fixed (u, v), and the explicit d/du, d/dv (C_RB).
    d_u_r = np.array([-(hydro[LINEAR_SURGE] + 2.0 * hydro[QUADRATIC_SURGE] * abs(u_r)),
                      -Xa * r, (Xa - Ya) * v_r])
    d_v_r = np.array([Ya * r, -(hydro[LINEAR_SWAY] + 2.0 * hydro[QUADRATIC_SWAY] * abs(v_r)),
                      (Xa - Ya) * u_r])
    d_r = np.array([m * v + Ya * v_r, -m * u - Xa * u_r,
                    -(hydro[LINEAR_YAW] + 2.0 * hydro[QUADRATIC_YAW] * abs(r))])
    partial = np.zeros((3, n))
    partial[:, 3] = d_u_r
    partial[1, 3] += -m * r  # du_r/du = 1
    partial[:, 4] = d_v_r
    partial[0, 4] += m * r   # dv_r/dv = 1
    partial[:, 5] = d_r
    current = layout[0]
    if current >= 0:  # u_r = u - (c V_x + s V_y), v_r = v - (-s V_x + c V_y)
        for i in range(3):
            partial[i, 2] = -d_u_r[i] * across + d_v_r[i] * along
            partial[i, current] = -c * d_u_r[i] + s * d_v_r[i]
            partial[i, current + 1] = -s * d_u_r[i] - c * d_v_r[i]
    for i in range(3):
        for col in range(n):
            total = 0.0
            for j in range(3):
                total += mass_inverse[i, j] * partial[j, col]
            out[3 + i, col] = total
    disturbance = layout[1]
    if disturbance >= 0:
        for i in range(3):
            out[3 + i, disturbance + i] += 1.0
    if current >= 0 and reversion[0] != 0.0:
        out[current, current] = -reversion[0]
        out[current + 1, current + 1] = -reversion[0]
    loss = layout[2]
    if loss >= 0:
        for i in range(3):
            for col in range(thruster_matrix.shape[1]):
                total = 0.0
                for j in range(3):
                    total += -mass_inverse[i, j] * (thruster_matrix[j, col] * thrust[col])
                out[3 + i, loss + col] = total


@_compiled
def _matmul_into(a, b, out, transposed=False):
    """out = a b (``transposed``: a b^T, the sums of a b with a copy of b^T term for term),
    written whole (a's zeros skipped: the Jacobian and Phi are sparse)."""
    n, inner = a.shape
    m = b.shape[0] if transposed else b.shape[1]
    for i in range(n):
        for j in range(m):
            out[i, j] = 0.0
        for p in range(inner):
            factor = a[i, p]
            if factor != 0.0:
                for j in range(m):
                    out[i, j] += factor * (b[j, p] if transposed else b[p, j])


@_compiled
def _matmul(a, b):
    out = np.empty((a.shape[0], b.shape[1]))
    _matmul_into(a, b, out)
    return out


@_compiled
def predict_into(x, P, thrust, dt, noise_density, hydro, mass_inverse, thruster_matrix, layout,
                 reversion, x_out, P_out):
    """(x_out, P_out) = the prediction of (x, P) over dt > 0 with the thrust held (one vehicle):
    one RK4 step of the mean, P <- Phi P Phi^T + Q_c dt with Phi = I + A + A^2/2 + A^3/6 +
    A^4/24 (in Horner's form), A = F dt (F at the interval's start), symmetrised. The work arrays
    are allocated once."""
    n = x.shape[0]
    rates, stage = np.empty((4, n)), np.empty(n)
    constants = (hydro, mass_inverse, thruster_matrix, layout, reversion)
    derivatives_into(x, thrust, *constants, rates[0])
    for step in range(1, 4):  # x + dt/2 k1, x + dt/2 k2, x + dt k3
        scale = dt if step == 3 else 0.5 * dt
        for i in range(n):
            stage[i] = x[i] + scale * rates[step - 1, i]
        derivatives_into(stage, thrust, *constants, rates[step])
    sixth = dt / 6.0
    for i in range(n):
        x_out[i] = x[i] + sixth * (rates[0, i] + 2.0 * rates[1, i] + 2.0 * rates[2, i]
                                   + rates[3, i])
    A, M, T, Phi = np.empty((n, n)), np.empty((n, n)), np.empty((n, n)), np.empty((n, n))
    jacobian_into(x, thrust, *constants, A)
    for i in range(n):
        for j in range(n):
            A[i, j] *= dt
    for i in range(n):  # M = I / 6 + A / 24
        for j in range(n):
            M[i, j] = (1.0 if i == j else 0.0) / 6.0 + A[i, j] / 24.0
    _matmul_into(A, M, T)
    for i in range(n):  # M = I / 2 + A (I / 6 + A / 24)
        for j in range(n):
            M[i, j] = (1.0 if i == j else 0.0) / 2.0 + T[i, j]
    _matmul_into(A, M, T)
    for i in range(n):  # Phi = I + A (I / 2 + ...)
        for j in range(n):
            Phi[i, j] = (1.0 if i == j else 0.0) + T[i, j]
    _matmul_into(A, Phi, T)
    for i in range(n):  # Phi = I + A (I + A (I / 2 + ...))
        for j in range(n):
            Phi[i, j] = (1.0 if i == j else 0.0) + T[i, j]
    _matmul_into(Phi, P, M)
    _matmul_into(M, Phi, T, True)  # Phi P Phi^T
    for i in range(n):
        for j in range(n):
            P_out[i, j] = 0.5 * ((T[i, j] + noise_density[i, j] * dt)
                                 + (T[j, i] + noise_density[j, i] * dt))


@_compiled
def project_into(x, P, loss, k, max_variance):
    """In place: each loss estimate x[loss:loss + k] onto [0, 1], its variance capped at
    ``max_variance`` by scaling its row and column (one vehicle)."""
    for j in range(loss, loss + k):
        x[j] = min(max(x[j], 0.0), 1.0)
    n = x.shape[0]
    scale = np.ones(n)
    excess = False
    for j in range(loss, loss + k):
        if P[j, j] > max_variance:
            excess = True
        scale[j] = math.sqrt(min(1.0, max_variance / P[j, j]))
    if excess:
        for i in range(n):
            for j in range(n):
                P[i, j] = P[i, j] * (scale[i] * scale[j])


@_compiled
def derivatives_rows(x, thrust, hydro, mass_inverse, thruster_matrix, layout, reversion, out):
    """:func:`derivatives_into` of each row of a stack (x (N, n), thrust (N, k), out (N, n))."""
    for row in range(x.shape[0]):
        derivatives_into(x[row], thrust[row], hydro, mass_inverse, thruster_matrix, layout,
                         reversion, out[row])


@_compiled
def jacobian_rows(x, thrust, hydro, mass_inverse, thruster_matrix, layout, reversion, out):
    """:func:`jacobian_into` of each row of a stack (out (N, n, n))."""
    for row in range(x.shape[0]):
        jacobian_into(x[row], thrust[row], hydro, mass_inverse, thruster_matrix, layout,
                      reversion, out[row])


@_compiled
def predict_rows(x, P, thrust, dt, noise_density, hydro, mass_inverse, thruster_matrix, layout,
                 reversion, x_out, P_out):
    """:func:`predict_into` of each row of a stack with its dt (N,); a row whose dt <= 0 is
    copied unchanged."""
    for row in range(x.shape[0]):
        if dt[row] > 0.0:
            predict_into(x[row], P[row], thrust[row], dt[row], noise_density, hydro,
                         mass_inverse, thruster_matrix, layout, reversion, x_out[row],
                         P_out[row])
        else:
            x_out[row] = x[row]
            P_out[row] = P[row]


@_compiled
def project_rows(x, P, loss, k, max_variance):
    """:func:`project_into` of each row of a stack, in place."""
    for row in range(x.shape[0]):
        project_into(x[row], P[row], loss, k, max_variance)


@_compiled
def extrapolated_pose_into(x, dt, out):
    """out = x[:3] + dt J(psi) nu: the pose rows of x + dt f(x, thrust), which do not read the
    thrust (one vehicle; dt <= 0: x[:3])."""
    if dt > 0.0:
        rate = _kinematics(math.cos(x[2]), math.sin(x[2]), x[3], x[4], x[5])
        for i in range(3):
            out[i] = x[i] + dt * rate[i]
    else:
        for i in range(3):
            out[i] = x[i]


@_compiled
def extrapolated_pose_rows(x, dt, out):
    """:func:`extrapolated_pose_into` of each row of a stack with its dt (N,)."""
    for row in range(x.shape[0]):
        extrapolated_pose_into(x[row], dt[row], out[row])


@_compiled
def correct_into(x, P, indices, z, R, x_out, P_out):
    """(x_out, P_out) = the Kalman correction of (x, P) with z = x[indices] + v, v ~ N(0, R)
    (one vehicle; H selects ``indices``, m = 1 or 2 of them): S = H P H^T + R, K = P H^T S^-1,
    x + K (z - H x), the Joseph form (I - K H) P (I - K H)^T + K R K^T, symmetrised."""
    n, m = x.shape[0], indices.shape[0]
    S = np.empty((m, m))
    for a in range(m):
        for b in range(m):
            S[a, b] = P[indices[a], indices[b]] + R[a, b]
    inverse = np.empty((m, m))
    if m == 1:
        inverse[0, 0] = 1.0 / S[0, 0]
    else:
        determinant = S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]
        inverse[0, 0], inverse[1, 1] = S[1, 1] / determinant, S[0, 0] / determinant
        inverse[0, 1], inverse[1, 0] = -S[0, 1] / determinant, -S[1, 0] / determinant
    K = np.zeros((n, m))
    for i in range(n):
        for b in range(m):
            for a in range(m):
                K[i, b] += P[i, indices[a]] * inverse[a, b]
    for i in range(n):
        total = 0.0
        for a in range(m):
            total += K[i, a] * (z[a] - x[indices[a]])
        x_out[i] = x[i] + total
    I_KH = np.eye(n)
    for i in range(n):
        for a in range(m):
            I_KH[i, indices[a]] -= K[i, a]
    joseph = np.empty((n, n))
    _matmul_into(_matmul(I_KH, P), I_KH, joseph, True)
    KR = _matmul(K, R)
    for i in range(n):
        for j in range(n):
            total = 0.0
            for a in range(m):
                total += KR[i, a] * K[j, a]
            joseph[i, j] += total
    for i in range(n):
        for j in range(n):
            P_out[i, j] = 0.5 * (joseph[i, j] + joseph[j, i])


@_compiled
def correct_rows(x, P, indices, z, R, x_out, P_out):
    """:func:`correct_into` of each row of a stack (z (N, m))."""
    for row in range(x.shape[0]):
        correct_into(x[row], P[row], indices, z[row], R, x_out[row], P_out[row])


@_compiled
def disturbance_force_into(x, hydro, mass_matrix, layout, out):
    """out = the body force the augmented states add to the nominal model at x (one vehicle):
    hydro(nu, nu_r) - hydro(nu, nu) (with the current state) + M b (with the bias state)."""
    out[:] = 0.0
    u, v, r = x[3], x[4], x[5]
    if layout[0] >= 0:
        _, _, u_r, v_r, _, _ = _relative(x, layout)
        relative = _hydrodynamic_force(hydro, u, v, r, u_r, v_r, r)
        still = _hydrodynamic_force(hydro, u, v, r, u, v, r)
        for i in range(3):
            out[i] += relative[i] - still[i]
    disturbance = layout[1]
    if disturbance >= 0:
        for i in range(3):
            total = 0.0
            for j in range(3):
                total += mass_matrix[i, j] * x[disturbance + j]
            out[i] += total


@_compiled
def disturbance_force_rows(x, hydro, mass_matrix, layout, out):
    """:func:`disturbance_force_into` of each row of a stack (x (N, n), out (N, 3))."""
    for row in range(x.shape[0]):
        disturbance_force_into(x[row], hydro, mass_matrix, layout, out[row])


@_compiled
def pose_estimate_of(estimate, bookkeeping, t, t_last_column, history_size_column):
    """The pose estimate of one vehicle's filter at time t from its discrete state:
    :func:`extrapolated_pose_into` of the estimate group's x with dt = t - t_N (0 before the
    first update: an empty history), t_N and the history size in the bookkeeping group's
    columns given."""
    dt = t - bookkeeping[t_last_column] if bookkeeping[history_size_column] > 0 else 0.0
    out = np.empty(3)
    extrapolated_pose_into(estimate, dt, out)
    return out


@_compiled
def world_velocity_estimate_of(estimate, n, bookkeeping, t, t_last_column, history_size_column,
                               thrust, hydro, mass_inverse, thruster_matrix, layout, reversion):
    """The world velocity estimate of one vehicle's filter at time t from its discrete state:
    eta_dot = J(psi) nu (``kinematics``) of x_N + dt f(x_N, thrust), dt = t - t_N (x_N itself
    before the first update or at dt = 0); the estimate group's leading n entries are x_N."""
    x = estimate[:n].copy()
    dt = t - bookkeeping[t_last_column] if bookkeeping[history_size_column] > 0 else 0.0
    if dt > 0.0:
        rate = np.empty(n)
        derivatives_into(x, thrust, hydro, mass_inverse, thruster_matrix, layout, reversion,
                         rate)
        x = x + dt * rate
    out = np.empty(3)
    out[0], out[1], out[2] = _kinematics(math.cos(x[2]), math.sin(x[2]), x[3], x[4], x[5])
    return out


def drop_stale_kernels(kernels, sources, stamp_name) -> bool:
    """Flush the disk cache of every kernel of ``kernels`` (so that each compiles afresh on its
    next call) unless the stamp file ``stamp_name`` beside the cache holds the hash of the
    current ``sources`` (the files the kernels inline besides their own), then write that
    stamp. True when it flushed the caches and wrote the stamp; False when the stamp was current
    or the cache folder cannot be written. Call it at import, before any kernel runs."""
    digest = hashlib.sha256()
    for source in sources:
        with open(source, "rb") as handle:
            digest.update(handle.read())
    stamp = digest.hexdigest()
    path = os.path.join(kernels[0].stats.cache_path, stamp_name)
    try:
        with open(path, encoding="ascii") as handle:
            if handle.read() == stamp:
                return False
    except OSError:
        pass
    try:
        for kernel in kernels:
            kernel.recompile()  # nothing compiled yet in this process: only the cache is flushed
        temporary = f"{path}.{os.getpid()}"
        with open(temporary, "w", encoding="ascii") as handle:
            handle.write(stamp)
        os.replace(temporary, path)
    except OSError:
        return False
    return True


drop_stale_kernels(KERNELS, (vehicle_model.__file__,), "ekf_kernels.vehicle-stamp")
