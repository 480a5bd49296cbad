"""Gains of the sampled (multi-rate) observer: a discrete-time LMI with a noise-gain bound.

Without its correction terms the paper's observer (Eq. 15, 17) predicts ``eta_ddot = F_hat +
G(psi) u`` per axis: a double integrator. The sampled observer of
``auv_drake.blocks.multirate_observer`` keeps that prediction between measurements and corrects at each
measurement's timestamp. Per axis, with ``x = [p; v]`` (position or heading, and its rate) and a
channel sampled every ``h`` seconds:

    A_d = [[1, h], [0, 1]],   C = [1, 0],   y_k = C x(t_k) + n_k            (one axis)
    x_hat^+(t_k) = x_hat^-(t_k) + K (y_k - C x_hat^-(t_k)),   K = [k_p; k_v]
    x_hat^-(t_{k+1}) = A_d x_hat^+(t_k) + [h^2/2; h] a_k     (a_k: the predicted acceleration)

With a perfect acceleration model the error ``e = x - x_hat`` obeys, on the timestamps,

    prior (predictor form):   e^-_{k+1} = A_d (I - K C) e^-_k - A_d K n_k
    posterior (filter form):  e^+_{k+1} = (I - K C) A_d e^+_k - K n_{k+1}

The two closed loops ``A_d (I - K C)`` and ``(I - K C) A_d`` have the same eigenvalues (AB and BA),
so they decay alike. The observer's estimate between two corrections is ``Phi(t - t_k) x_hat^+``
with ``Phi(dt) = [[1, dt], [0, 1]]``; a latency L delays when the correction is made, not what it
is (the observer corrects at the timestamp and propagates, so latency is compensated exactly), and
the estimate the controller receives at the delivery time ``t_k + L`` has the error
``Phi(L) e^+_k``. The performance output is therefore

    z_k = W Phi(L) e^+_k,    W = [[w_p, 0], [0, 1]]  (rows with weight 0 dropped)

(velocity error, and optionally position error weighted by ``position_weight`` w_p in 1/s).

The design works in the posterior form, where the change of variables ``Y = P K`` makes every
constraint linear: ``P (I - K C) A_d = P A_d - Y C A_d`` and ``P (-K) = -Y``. In variables
``P = P^T > 0``, ``Y`` and ``g = gamma^2`` it minimises g subject to

  (a) decay:  [[alpha^2 P, A_cl^T P], [P A_cl, P]] >= 0,   A_cl = (I - K C) A_d
      (so A_cl^T P A_cl <= alpha^2 P: spectral radius <= alpha, alpha = exp(-decay_rate h));
  (b) discrete bounded-real lemma (l2 gain from n to z at most gamma):
      [[P, P A_cl, P B, 0], [A_cl^T P, P, 0, Cz^T], [B^T P, 0, g, 0], [0, Cz, 0, I]] >= 0,
      B = -K, Cz = W Phi(L);
  (c) optionally a gain bound |K| <= max_gain through the convex sufficient condition
      [[P, Y], [Y^T, max_gain^2 p_lo]] >= 0, P >= p_lo I   (K^T P K <= max_gain^2 p_lo).

The SDP is solved in the scaled coordinates ``[p; h v]`` (``A_d = [[1, 1], [0, 1]]``, well
conditioned for any h) and mapped back. Every result is verified by ``check_sampled_observer_gains``
in plain numpy (the eigenvalues of the two LMI matrices, the closed loop's spectral radius and its
H-infinity norm on a frequency grid). One P certifies both (a) and (b), so gamma is an upper
bound of the true l2 gain (reported beside it), not equal to it. For white noise of standard deviation sigma, the RMS of z is
at most ``gamma sigma`` (the H2 norm is below the H-infinity norm for one input); the design also
reports the exact steady-state RMS of the velocity error (discrete Lyapunov equation).
"""

import dataclasses
import math

import numpy as np

from auv_drake.model.observer_lmi import DEFAULT_SOLVERS, DesignRecord, solve_for_certificate

#: Margin of the SDP's LMIs (scaled coordinates): the solver must leave this much positive
#: definiteness, so the numpy check (which accepts eigenvalues >= 0) is not decided by rounding.
LMI_MARGIN = 1e-7
#: The decay constraint is solved at alpha * (1 - ALPHA_TIGHTENING) for the same reason.
ALPHA_TIGHTENING = 1e-5


class SampledObserverDesignError(ValueError):
    """The requested sampled-observer design is infeasible; the message names the constraint."""


def transition_matrix(dt) -> np.ndarray:
    """Phi(dt) = [[1, dt], [0, 1]]: the double integrator's state transition over dt."""
    return np.array([[1.0, float(dt)], [0.0, 1.0]])


def closed_loop_matrices(K, sample_period):
    """(A_prior, A_posterior) = (A_d (I - K C), (I - K C) A_d) for one axis (2x2 each)."""
    K = np.asarray(K, dtype=float).reshape(2, 1)
    A_d = transition_matrix(sample_period)
    C = np.array([[1.0, 0.0]])
    injection = np.eye(2) - K @ C
    return A_d @ injection, injection @ A_d


def performance_matrix(latency=0.0, position_weight=0.0) -> np.ndarray:
    """Cz = W Phi(latency): rows [w_p * position error,] velocity error at the delivery time."""
    Phi = transition_matrix(latency)
    rows = []
    if position_weight > 0:
        rows.append(position_weight * Phi[0])
    rows.append(Phi[1])
    return np.array(rows)


def decay_lmi_matrix(K, P, sample_period, alpha) -> np.ndarray:
    """[[alpha^2 P, A_cl^T P], [P A_cl, P]] (4x4), A_cl = (I - K C) A_d; >= 0 certifies decay."""
    P = np.asarray(P, dtype=float)
    _, A_cl = closed_loop_matrices(K, sample_period)
    return np.block([[alpha**2 * P, A_cl.T @ P], [P @ A_cl, P]])


def bounded_real_lmi_matrix(K, P, sample_period, gamma, latency=0.0, position_weight=0.0):
    """The bounded-real-lemma matrix of constraint (b); >= 0 certifies an l2 gain <= gamma."""
    P = np.asarray(P, dtype=float)
    K = np.asarray(K, dtype=float).reshape(2, 1)
    _, A_cl = closed_loop_matrices(K, sample_period)
    Cz = performance_matrix(latency, position_weight)
    outputs = Cz.shape[0]
    B = -K
    return np.block([
        [P, P @ A_cl, P @ B, np.zeros((2, outputs))],
        [A_cl.T @ P, P, np.zeros((2, 1)), Cz.T],
        [B.T @ P, np.zeros((1, 2)), np.array([[gamma**2]]), np.zeros((1, outputs))],
        [np.zeros((outputs, 2)), Cz, np.zeros((outputs, 1)), np.eye(outputs)],
    ])


def noise_gain_frequency_response(K, sample_period, latency=0.0, position_weight=0.0,
                                  points=4001) -> float:
    """max over omega of ||Cz (e^{j omega} I - A_cl)^-1 B||: the H-infinity norm (l2 gain) from
    the noise to z, on a frequency grid (independent of any LMI). inf if A_cl is not Schur."""
    K = np.asarray(K, dtype=float).reshape(2, 1)
    _, A_cl = closed_loop_matrices(K, sample_period)
    if np.max(np.abs(np.linalg.eigvals(A_cl))) >= 1:
        return math.inf
    Cz = performance_matrix(latency, position_weight)
    z = np.exp(1j * np.linspace(0.0, math.pi, points))
    # (z I - A_cl)^-1 (-K) for every frequency at once (a stack of 2x2 solves).
    resolvent = z[:, None, None] * np.eye(2) - A_cl
    responses = Cz @ np.linalg.solve(resolvent, np.broadcast_to(-K, (points, 2, 1)))
    return float(np.max(np.linalg.norm(responses, ord=2, axis=(1, 2))))


def velocity_error_rms_per_noise(K, sample_period, latency=0.0) -> float:
    """Steady-state RMS of the velocity error at the delivery time per unit white-noise std.

    Solves Sigma = A_cl Sigma A_cl^T + K K^T (posterior form) and returns sqrt(Sigma_vv);
    the latency does not change the velocity error (Phi(L) keeps v). inf if not Schur.
    """
    K = np.asarray(K, dtype=float).reshape(2, 1)
    _, A_cl = closed_loop_matrices(K, sample_period)
    if np.max(np.abs(np.linalg.eigvals(A_cl))) >= 1:
        return math.inf
    from scipy.linalg import solve_discrete_lyapunov

    Sigma = solve_discrete_lyapunov(A_cl, K @ K.T)
    Cv = performance_matrix(latency, 0.0)
    return float(math.sqrt(max(0.0, (Cv @ Sigma @ Cv.T)[0, 0])))


@dataclasses.dataclass
class SampledObserverCheck:
    """Result of ``check_sampled_observer_gains`` (plain numpy, independent of the solver).

    ``failures`` lists each failed condition among "P not positive definite", "spectral radius
    above alpha", "decay LMI (a) not positive semidefinite", "bounded-real LMI (b) not positive
    semidefinite"; empty when the certificate holds.
    """

    # True when P > 0, rho(A_cl) <= alpha and both LMI matrices are positive semidefinite.
    feasible: bool
    # Names of the failed conditions.
    failures: list
    # Spectral radius of the closed loop (both forms agree; the larger is reported).
    spectral_radius: float
    # ||A_cl||_P = sqrt(lambda_max(P^-1 A_cl^T P A_cl)): the contraction factor P certifies.
    certified_alpha: float
    # Smallest eigenvalue of the decay LMI (a) and of the bounded-real LMI (b).
    decay_lmi_min_eigenvalue: float
    bounded_real_lmi_min_eigenvalue: float
    # Eigenvalues of P (ascending).
    P_eigenvalues: np.ndarray

    @property
    def failure(self) -> str:
        """The failed conditions joined by "; " ("" when feasible)."""
        return "; ".join(self.failures)


def _min_eigenvalue(matrix):
    matrix = np.asarray(matrix, dtype=float)
    return float(np.linalg.eigvalsh(0.5 * (matrix + matrix.T))[0])


def check_sampled_observer_gains(K, P, sample_period, alpha, gamma, latency=0.0,
                                 position_weight=0.0, tolerance=0.0) -> SampledObserverCheck:
    """Verify the certificate (P, K) of ``design_sampled_observer_gains`` with plain numpy.

    Args:
      K: the per-axis gain [k_p, k_v] (1, 1/s). P: the 2x2 certificate (original coordinates).
      sample_period: h (s). alpha: the decay factor per sample (0 < alpha <= 1).
      gamma: the claimed l2 gain from the noise to z. latency, position_weight: as in the design.
      tolerance: eigenvalues of the LMI matrices must be >= -tolerance (default 0: strict).
    """
    K = np.asarray(K, dtype=float).reshape(2)
    P = np.asarray(P, dtype=float)
    if P.shape != (2, 2):
        raise ValueError(f"P must be 2x2, got shape {P.shape}")
    if not sample_period > 0:
        raise ValueError(f"sample_period must be > 0 s, got {sample_period}")
    failures = []
    P = 0.5 * (P + P.T)
    P_eigenvalues = np.linalg.eigvalsh(P)
    if not P_eigenvalues[0] > 0:
        failures.append("P not positive definite")
    A_prior, A_posterior = closed_loop_matrices(K, sample_period)
    spectral_radius = float(max(np.max(np.abs(np.linalg.eigvals(A_prior))),
                                np.max(np.abs(np.linalg.eigvals(A_posterior)))))
    if not spectral_radius <= alpha:
        failures.append("spectral radius above alpha")
    if P_eigenvalues[0] > 0:
        contraction = np.linalg.solve(P, A_posterior.T @ P @ A_posterior)
        certified_alpha = float(math.sqrt(max(0.0, np.max(np.linalg.eigvals(contraction).real))))
    else:
        certified_alpha = math.inf
    decay_min = _min_eigenvalue(decay_lmi_matrix(K, P, sample_period, alpha))
    if not decay_min >= -tolerance:
        failures.append("decay LMI (a) not positive semidefinite")
    bounded_real_min = _min_eigenvalue(bounded_real_lmi_matrix(
        K, P, sample_period, gamma, latency, position_weight))
    if not bounded_real_min >= -tolerance:
        failures.append("bounded-real LMI (b) not positive semidefinite")
    return SampledObserverCheck(
        feasible=not failures, failures=failures, spectral_radius=spectral_radius,
        certified_alpha=certified_alpha, decay_lmi_min_eigenvalue=decay_min,
        bounded_real_lmi_min_eigenvalue=bounded_real_min, P_eigenvalues=P_eigenvalues)


@dataclasses.dataclass
class SampledObserverDesign(DesignRecord):
    """Result of ``design_sampled_observer_gains``; fields are plain Python (JSON-ready)."""

    # The per-axis correction gain K = [k_p, k_v] (1, 1/s).
    K: list
    # The 2x2 certificate P (original coordinates [p; v]).
    P: list
    # What was asked: sample period h (s), latency (s), noise std (m or rad), decay rate (1/s).
    sample_period: float
    latency: float
    noise_std: float
    requested_decay_rate: float
    # alpha = exp(-requested_decay_rate h), the decay factor per sample imposed by (a).
    alpha: float
    # ||A_cl||_P <= alpha and the decay rate it guarantees, -ln(certified_alpha) / h (1/s).
    certified_alpha: float
    guaranteed_decay_rate: float
    # The closed loop's spectral radius and its rate -ln(rho) / h (1/s): the asymptotic decay.
    spectral_radius: float
    spectral_decay_rate: float
    # gamma: certified l2 gain from the measurement noise to z (velocity error at the delivery
    # time, m/s per m; plus position_weight * position error when that weight is > 0).
    noise_gain: float
    # The actual l2 gain (H-infinity norm, frequency grid) of the same map: gamma bounds it
    # conservatively, because one P certifies both (a) and (b).
    noise_gain_actual: float
    # gamma * noise_std: bound on the RMS of z under white noise of that std (m/s).
    velocity_error_rms_bound: float
    # Exact steady-state RMS of the velocity error under white noise of noise_std (m/s).
    velocity_error_rms: float
    # Weight of the position error in z (1/s; 0: velocity error only), and the gain bound asked.
    position_weight: float
    max_gain: float
    # The cvxpy solver that produced the design.
    solver: str
    # The independent numpy check of the result.
    check: SampledObserverCheck = dataclasses.field(repr=False)


def _check_request(sample_period, latency, noise_std, decay_rate, max_gain, max_noise_gain,
                   position_weight):
    def number(name, value, ok, rule):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and ok(value)):
            raise ValueError(f"design_sampled_observer_gains: {name} must be {rule}, "
                             f"got {value!r}")

    number("sample_period", sample_period, lambda v: v > 0, "a finite time > 0 s")
    number("latency", latency, lambda v: v >= 0, "a finite time >= 0 s")
    number("noise_std", noise_std, lambda v: v >= 0, "finite and >= 0")
    number("decay_rate", decay_rate, lambda v: v > 0, "a finite rate > 0 1/s")
    number("position_weight", position_weight, lambda v: v >= 0, "finite and >= 0 (1/s)")
    if max_gain is not None:
        number("max_gain", max_gain, lambda v: v > 0, "None or finite and > 0")
    if max_noise_gain is not None:
        number("max_noise_gain", max_noise_gain, lambda v: v > 0, "None or finite and > 0")


class _Problem:
    """The SDP in scaled coordinates [p; h v]; returns (K, P) in original coordinates or None."""

    def __init__(self, sample_period, latency, position_weight, max_gain, with_noise_gain=True):
        import cvxpy as cp

        h = float(sample_period)
        self.h = h
        self.scale = np.diag([1.0, h])  # x_scaled = scale @ x
        A = np.array([[1.0, 1.0], [0.0, 1.0]])  # A_d in scaled coordinates
        C = np.array([[1.0, 0.0]])
        # z scaled by h so its velocity row is O(1): Cz_scaled = h Cz scale^-1, gamma_scaled = h gamma.
        Cz = h * performance_matrix(latency, position_weight) @ np.linalg.inv(self.scale)
        outputs = Cz.shape[0]
        self.P = cp.Variable((2, 2), symmetric=True)
        self.Y = cp.Variable((2, 1))
        self.alpha_squared = cp.Parameter(nonneg=True)
        PA = self.P @ A - self.Y @ C @ A  # P (I - K C) A_d, linear in P, Y
        decay = cp.bmat([[self.alpha_squared * self.P, PA.T], [PA, self.P]])  # (a)
        constraints = [0.5 * (decay + decay.T) >> LMI_MARGIN * np.eye(4),
                       self.P >> LMI_MARGIN * np.eye(2)]
        if with_noise_gain:
            self.g = cp.Variable(nonneg=True)
            bounded_real = cp.bmat([  # (b), B = -K: P B = -Y
                [self.P, PA, -self.Y, np.zeros((2, outputs))],
                [PA.T, self.P, np.zeros((2, 1)), Cz.T],
                [-self.Y.T, np.zeros((1, 2)), cp.reshape(self.g, (1, 1), order="C"),
                 np.zeros((1, outputs))],
                [np.zeros((outputs, 2)), Cz, np.zeros((outputs, 1)), np.eye(outputs)],
            ])
            constraints.append(0.5 * (bounded_real + bounded_real.T)
                               >> LMI_MARGIN * np.eye(5 + outputs))
            objective = cp.Minimize(self.g)
        else:
            self.g = None
            constraints.append(cp.trace(self.P) == 1.0)  # (a) is homogeneous: fix the scale
            objective = cp.Minimize(0)
        if max_gain is not None:
            # (c) in original coordinates: P = S Ps S, Y = P K = S Ys (S = scale).
            S = self.scale
            P_original = S @ self.P @ S
            Y_original = S @ self.Y
            self.p_low = cp.Variable(nonneg=True)
            gain = cp.bmat([[P_original, Y_original],
                            [Y_original.T, cp.reshape(max_gain**2 * self.p_low, (1, 1),
                                                      order="C")]])
            constraints += [0.5 * (gain + gain.T) >> 0, P_original >> self.p_low * np.eye(2),
                            self.p_low >= LMI_MARGIN]
        self.problem = cp.Problem(objective, constraints)

    def solve(self, alpha, solvers, accept=None):
        """(K, P, gamma or None, solver) or None when no solver finds a solution.

        Each solver is tried in turn until one answers with a solution that ``accept(K, P,
        gamma)`` (when given) returns None for; otherwise ``accept`` returns why it refuses.
        ``self.attempts`` lists, per solver tried, what it answered (for error messages).
        """
        self.alpha_squared.value = float(alpha) ** 2
        self.attempts = []
        for solver in solvers:
            P_scaled, failure = solve_for_certificate(self.problem, self.P, solver)
            if P_scaled is None:
                self.attempts.append(f"{solver}: {failure}")
                continue
            K = np.linalg.inv(self.scale) @ np.linalg.solve(P_scaled, self.Y.value)
            # z was scaled by h, so the certificate of the unscaled output is P / h^2 (divide
            # the bounded-real inequality's Schur complement by h^2).
            P = self.scale @ P_scaled @ self.scale / self.h**2
            gamma = None if self.g is None else math.sqrt(max(0.0, float(self.g.value))) / self.h
            refusal = None if accept is None else accept(K.ravel(), P, gamma)
            if refusal is not None:
                self.attempts.append(f"{solver}: answer failed the numpy check ({refusal})")
                continue
            return K.ravel(), P, gamma, solver
        return None


def _fastest_decay(sample_period, max_gain, solvers, latency, position_weight):
    """Smallest alpha (and its rate) the decay constraint (a), with the gain bound (c) when given,
    can certify: bisection on alpha in (0, 1). None if even alpha = 1 fails."""
    problem = _Problem(sample_period, latency, position_weight, max_gain, with_noise_gain=False)

    def ok(alpha):
        result = problem.solve(alpha, solvers)
        if result is None:
            return False
        K, P, _, _ = result
        return _min_eigenvalue(decay_lmi_matrix(K, P, sample_period, alpha)) >= 0

    if not ok(1.0):
        return None
    low, high = 0.0, 1.0
    for _ in range(40):
        middle = 0.5 * (low + high)
        if ok(middle):
            high = middle
        else:
            low = middle
        if high - low < 1e-6:
            break
    return high


def design_sampled_observer_gains(sample_period, latency=0.0, noise_std=0.0, decay_rate=1.0,
                                  max_gain=None, *, position_weight=0.0, max_noise_gain=None,
                                  solvers=DEFAULT_SOLVERS) -> SampledObserverDesign:
    """Design the per-axis gain K = [k_p; k_v] of the sampled observer (module docstring, (a)-(c)).

    Minimises the l2 gain gamma from the measurement noise to z (velocity error at the delivery
    time, plus ``position_weight`` times the position error) subject to a spectral radius
    <= alpha = exp(-decay_rate * sample_period) and, optionally, |K| <= max_gain.

    Args:
      sample_period: h, the channel's sample period (s, > 0).
      latency: the measurement's latency (s, >= 0); enters z through Phi(latency).
      noise_std: the measurement noise std (m or rad, >= 0); only scales the reported RMS.
      decay_rate: the requested decay rate of the estimation error (1/s, > 0).
      max_gain: None or the bound on |K| = sqrt(k_p^2 + k_v^2) (mixed units, as in
        ``observer_design``).
      position_weight: weight of the position error in z (1/s, >= 0).
      max_noise_gain: None or the largest acceptable gamma (m/s per m).
      solvers: cvxpy solver names, tried in order.

    Raises:
      SampledObserverDesignError (a ValueError) naming the constraint that fails: the gain bound
      (c) with the fastest decay it allows, the decay constraint (a) with the fastest decay the
      solver can certify, or the noise-gain bound with the smallest gamma reachable.
      ValueError for malformed arguments (naming the argument).
    """
    import cvxpy as cp

    _check_request(sample_period, latency, noise_std, decay_rate, max_gain, max_noise_gain,
                   position_weight)
    available = set(cp.installed_solvers())
    usable = [name for name in solvers if name in available]
    if not usable:
        raise SampledObserverDesignError(
            f"none of the solvers {list(solvers)} is installed (cvxpy has {sorted(available)})")
    h = float(sample_period)
    alpha = math.exp(-float(decay_rate) * h)
    problem = _Problem(h, latency, position_weight, max_gain)

    def independently_checked(K, P, gamma):
        check = check_sampled_observer_gains(K, P, h, alpha, gamma, latency, position_weight)
        return None if check.feasible else check.failure

    # A solver's answer that fails the numpy check is a failure of that solver: the next one is
    # tried, and the error names what each answered.
    result = problem.solve(alpha * (1.0 - ALPHA_TIGHTENING), usable, independently_checked)
    if result is None:
        _raise_infeasible(h, latency, position_weight, decay_rate, alpha, max_gain, usable,
                          "; ".join(problem.attempts))
    K, P, gamma, solver = result
    check = check_sampled_observer_gains(K, P, h, alpha, gamma, latency, position_weight)
    if max_noise_gain is not None and gamma > max_noise_gain:
        raise SampledObserverDesignError(
            f"noise gain bound (b) infeasible: decay rate {decay_rate:g} 1/s at h = {h:g} s needs "
            f"a noise gain gamma >= {gamma:.4g} > max_noise_gain = {max_noise_gain:g}; lower the "
            f"decay rate or raise max_noise_gain")
    rms_per_noise = velocity_error_rms_per_noise(K, h, latency)
    certified_alpha = check.certified_alpha
    return SampledObserverDesign(
        K=[float(k) for k in K], P=P.tolist(), sample_period=h, latency=float(latency),
        noise_std=float(noise_std), requested_decay_rate=float(decay_rate), alpha=alpha,
        certified_alpha=certified_alpha,
        guaranteed_decay_rate=(-math.log(certified_alpha) / h if certified_alpha > 0
                               else math.inf),
        spectral_radius=check.spectral_radius,
        spectral_decay_rate=(-math.log(check.spectral_radius) / h if check.spectral_radius > 0
                             else math.inf),
        noise_gain=float(gamma),
        noise_gain_actual=noise_gain_frequency_response(K, h, latency, position_weight),
        velocity_error_rms_bound=float(gamma) * float(noise_std),
        velocity_error_rms=rms_per_noise * float(noise_std),
        position_weight=float(position_weight),
        max_gain=math.inf if max_gain is None else float(max_gain), solver=solver, check=check)


def _raise_infeasible(h, latency, position_weight, decay_rate, alpha, max_gain, solvers,
                      attempts):
    """Find the binding constraint by relaxing them one at a time, and raise naming it and what
    each solver answered (``attempts``)."""
    detail = f" (solvers tried: {attempts})"
    asked = f"decay rate {decay_rate:g} 1/s at h = {h:g} s (alpha = {alpha:.4g})"
    if max_gain is not None:
        unbounded = _Problem(h, latency, position_weight, None).solve(
            alpha * (1.0 - ALPHA_TIGHTENING), solvers)
        if unbounded is not None:
            fastest = _fastest_decay(h, max_gain, solvers, latency, position_weight)
            reach = ("no decay at all" if fastest is None else
                     f"alpha >= {fastest:.4g}, i.e. at most {-math.log(fastest) / h:.4g} 1/s")
            raise SampledObserverDesignError(
                f"gain bound |K| <= {max_gain:g} (c) infeasible with the {asked}: with that bound "
                f"the decay constraint (a) reaches {reach}; lower the decay rate or raise "
                f"max_gain{detail}")
    fastest = _fastest_decay(h, None, solvers, latency, position_weight)
    if fastest is not None and fastest <= alpha * (1.0 - ALPHA_TIGHTENING):
        # (a) alone holds at the requested rate: what failed is the noise-gain LMI (b).
        weight = (f" (its performance output weighs the position error by position_weight = "
                  f"{position_weight:g} 1/s; a smaller weight scales the LMI better)"
                  if position_weight > 0 else "")
        raise SampledObserverDesignError(
            f"noise gain (b) could not be certified with the {asked}: the decay constraint "
            f"(a) alone holds (up to {-math.log(fastest) / h:.4g} 1/s), but no solver certified an "
            f"l2 gain bound from the noise to the error together with it{weight}{detail}")
    reach = ("nothing" if fastest is None else
             f"alpha >= {fastest:.4g}, i.e. at most {-math.log(fastest) / h:.4g} 1/s")
    raise SampledObserverDesignError(
        f"decay constraint (a) infeasible: {asked} is below the lower bound the solvers can "
        f"certify ({reach}); lower the decay rate or shorten the sample period"
        f"{detail}")


def format_report(design: SampledObserverDesign) -> str:
    """Text for ``auv-drake observer-design --sample-period --latency --noise``."""
    k_p, k_v = design.K
    lines = [
        f"Sampled observer design (discrete LMI, {design.solver}): h = {design.sample_period:g} s, "
        f"latency = {design.latency:g} s, noise std = {design.noise_std:g}",
        f"  gains K = [k_p, k_v] = [{k_p:.6g}, {k_v:.6g} 1/s]",
        f"  decay: requested {design.requested_decay_rate:g} 1/s (alpha = {design.alpha:.6g} per "
        f"sample); certified ||A_cl||_P = {design.certified_alpha:.6g} -> guaranteed "
        f"{design.guaranteed_decay_rate:.4g} 1/s; spectral radius {design.spectral_radius:.6g} "
        f"({design.spectral_decay_rate:.4g} 1/s)",
        f"  noise gain gamma (noise -> velocity error at delivery"
        + (f" + {design.position_weight:g} x position error" if design.position_weight > 0 else "")
        + f"): certified gamma = {design.noise_gain:.6g} (m/s per m; actual l2 gain "
        f"{design.noise_gain_actual:.6g})",
        f"  velocity error RMS under white noise of {design.noise_std:g}: "
        f"{design.velocity_error_rms:.4g} (bound gamma x std = "
        f"{design.velocity_error_rms_bound:.4g})",
    ]
    return "\n".join(lines)
