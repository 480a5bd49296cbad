"""The position-estimation floor: how well a causal estimator can know the vehicle's position
from a sampled, noisy, delayed position fix under the paper's Gauss-Markov current, for the
linearised translation.

The model. The horizontal translational dynamics linearised with one drag slope d on both body
axes (ODIN's surge and sway have the same mass with added mass m and the same drag, so with one
slope the model is isotropic and does not depend on the heading):

    p_dot = v,   m v_dot = -d (v - V n) + tau,   V_dot = -mu V + w          (Eq. 1-5 and 36)

with d = d_lin + 2 d_quad |u_r| the slope of (d_lin + d_quad |u_r|) u_r at a relative speed
|u_r| along a body axis (``relative_speed``), n = [cos beta, sin beta] the current's direction
and w the held noise of Eq. 36 (a fresh draw every ``sampling_period``,
``GaussMarkovCurrentLinearSystem``). The thrust tau is known to the controller, so it drops out
of the estimation error. The Kalman filter that knows this model exactly (mu, the noise's
variance, the direction) and gets every fix y_j = p(t_j) + noise at t_j + latency has the
smallest error covariance P(t) of any causal estimator of this model. Any controller's tracking
error e = p - p_ref splits into the estimation error p - E[p | fixes] and a part the controller
knows, and for a Gaussian error (symmetric, unimodal: Anderson's theorem) adding a known part
never makes E|e| smaller. Hence, per axis, for this linear model,

    mean |e_x| >= sqrt(2 / pi) * mean over t of sqrt(P_xx(t)).

What it is not: a proven bound for the nonlinear loop. The real drag slope differs per body axis
and varies along the path (and the floor grows with the slope: at |u_r| = 0 only the linear drag
couples the current); what the floor does show is the order of the error that the fix and the
current leave to ANY estimator, against which an estimator's own error
(``pose_estimate_mean_abs_error``) can be read. The unknown thruster fault and a filter that
does not know the current's statistics add to what the floor's filter is told. Dropouts and
outliers are not modelled (every fix arrives, Gaussian).
"""

import dataclasses
import math
from typing import Optional

import numpy as np
import scipy.linalg

from auv_drake.model.validation import check_number

#: The most filter steps (fixes plus noise redraws) one floor may take: about a minute here.
MAX_FLOOR_STEPS = 200_000
#: The smallest fix noise, m (below it the filter's innovation covariance is singular in floats).
MIN_FIX_NOISE = 1e-6

#: Index of the held noise w in the model's state [px, py, vx, vy, V, w].
_W = 5


@dataclasses.dataclass(frozen=True)
class EstimationFloor:
    """The floor of one (sensor, current, vehicle, relative speed) case.

    mean_abs_error: [x, y] lower bound on the time-averaged mean |p - p_ref|, m.
    rms_error: [x, y] the optimal estimate's RMS position error over time, m.
    filtered_rms_error: [x, y] RMS error just after a fix is processed (at its timestamp), m.
    drag: the linearised drag d, N s/m.
    """

    mean_abs_error: np.ndarray
    rms_error: np.ndarray
    filtered_rms_error: np.ndarray
    drag: float


def _model(drag: float, mass: float, mu: float, direction: float) -> np.ndarray:
    """A of z_dot = A z, z = [px, py, vx, vy, V, w] (w constant between draws)."""
    A = np.zeros((6, 6))
    A[0, 2] = A[1, 3] = 1.0
    A[2, 2] = A[3, 3] = -drag / mass
    A[2, 4] = drag / mass * math.cos(direction)
    A[3, 4] = drag / mass * math.sin(direction)
    A[4, 4] = -mu
    A[4, _W] = 1.0
    return A


def _redraw(P: np.ndarray, variance: float) -> np.ndarray:
    """P after a fresh, independent draw of w (its mean is known)."""
    P = P.copy()
    P[_W, :] = 0.0
    P[:, _W] = 0.0
    P[_W, _W] = variance
    return P


class _Propagator:
    """Exact covariance propagation of the model between two times, with the redraws of w at
    every multiple of the noise period in between."""

    def __init__(self, A, noise_period, noise_variance):
        self.A = A
        self.noise_period = noise_period
        self.noise_variance = noise_variance
        self._cache = {}

    def _phi(self, dt):
        key = round(dt, 12)
        if key not in self._cache:
            self._cache[key] = scipy.linalg.expm(self.A * dt)
        return self._cache[key]

    def __call__(self, P, t0, t1):
        h = self.noise_period
        t = t0
        k = math.floor(t0 / h + 1e-9) + 1  # the next redraw after t0
        while k * h <= t1 + 1e-12:
            Phi = self._phi(k * h - t)
            P = _redraw(Phi @ P @ Phi.T, self.noise_variance)
            t = k * h
            k += 1
        if t1 > t:
            Phi = self._phi(t1 - t)
            P = Phi @ P @ Phi.T
        return P


def position_estimation_floor(*, sample_period: float, latency: float, noise_std: float,
                              mu: float, noise_period: float, noise_variance: float,
                              direction: float, mass: float, linear_drag: float,
                              quadratic_drag: float, relative_speed: float,
                              horizon: Optional[float] = None,
                              samples_per_period: int = 20) -> EstimationFloor:
    """The floor (module docstring) for a position fix every ``sample_period`` s, taken with
    Gaussian ``noise_std`` m per axis and delivered ``latency`` s later; the current of Eq. 36
    (``mu`` 1/s, a draw of variance ``noise_variance`` (m/s^2)^2 every ``noise_period`` s,
    ``direction`` rad); the vehicle's ``mass`` (with added mass, kg) and drag
    (``linear_drag`` + 2 ``quadratic_drag`` ``relative_speed``, N s/m). ``horizon``: how long the
    filter runs before the average is taken (default: 1,000 fix periods or 120 s, the longer).
    Across the current's direction the model has no process noise, so that share of the error
    only decays as 1 / time: after 60 s at 10 Hz the floor is 0.3 % above its infinite-horizon
    value (the Riccati solution), after 120 s about 0.1 %. Raises ValueError naming a bad
    argument."""
    check_number("sample_period", sample_period, 0, strict=True, ceiling=1e3)
    check_number("latency", latency, 0, ceiling=1e3)
    check_number("noise_std", noise_std, 0, strict=True, floor=MIN_FIX_NOISE, ceiling=1e3,
                 reason="a fix without noise would make the floor zero")
    check_number("mu", mu, 0, strict=True, ceiling=1e6)
    check_number("noise_period", noise_period, 0, strict=True, ceiling=1e3)
    check_number("noise_variance", noise_variance, 0, ceiling=1e6)
    check_number("mass", mass, 0, strict=True, ceiling=1e6)
    check_number("linear_drag", linear_drag, 0, ceiling=1e6)
    check_number("quadratic_drag", quadratic_drag, 0, ceiling=1e6)
    check_number("relative_speed", relative_speed, 0, ceiling=100)
    check_number("direction", direction, -1e3, maximum=1e3)
    if (not isinstance(samples_per_period, int) or isinstance(samples_per_period, bool)
            or not 1 <= samples_per_period <= 1000):
        raise ValueError(f"samples_per_period must be an integer in [1, 1000], "
                         f"got {samples_per_period!r}")
    drag = linear_drag + 2.0 * quadratic_drag * relative_speed
    span = max(10 * sample_period, 10 * noise_period)  # the average's window, at the end
    shortest = latency + span + 100 * sample_period
    if horizon is None:
        horizon = max(1000 * sample_period, 120.0, shortest)
    check_number("horizon", horizon, shortest, reason="latency, the averaging window and 100 "
                 "fixes to become stationary", ceiling=1e6)
    steps = horizon / sample_period + horizon / noise_period
    if steps > MAX_FLOOR_STEPS:
        raise ValueError(
            f"horizon {horizon:g} s at a fix every {sample_period:g} s and a noise draw every "
            f"{noise_period:g} s is {steps:.3g} filter steps, more than {MAX_FLOOR_STEPS:,}: "
            "choose a slower fix, a longer noise period or a shorter horizon")
    propagate = _Propagator(_model(drag, mass, mu, direction), noise_period, noise_variance)
    H = np.zeros((2, 6))
    H[0, 0] = H[1, 1] = 1.0
    R = noise_std ** 2 * np.eye(2)
    # Prior: the vehicle's state and the current known roughly (1 m, 1 m/s; forgotten long before
    # the average is taken).
    P = np.diag([1.0, 1.0, 1.0, 1.0, 1.0, noise_variance])
    t = 0.0
    fixes = int(math.ceil(horizon / sample_period))
    filtered = []
    for j in range(fixes + 1):
        t_fix = j * sample_period
        P = propagate(P, t, t_fix)
        t = t_fix
        S = H @ P @ H.T + R
        K = np.linalg.solve(S, H @ P).T
        P = (np.eye(6) - K @ H) @ P
        P = 0.5 * (P + P.T)
        filtered.append((t_fix, P))
    # Average over the last fix periods: at time t the newest fix known is the last one taken at
    # or before t - latency.
    last_t, _ = filtered[-1]
    grid_start = last_t - span
    evaluations = int(round(span / sample_period)) * samples_per_period
    variances = []
    for i in range(evaluations):
        t_eval = grid_start + (i + 0.5) * span / evaluations
        known = int(math.floor((t_eval - latency) / sample_period + 1e-9))
        t_fix, P_fix = filtered[known]
        variances.append(np.diag(propagate(P_fix, t_fix, t_eval))[:2])
    variances = np.array(variances)
    filtered_tail = np.array([np.diag(P_f)[:2] for t_f, P_f in filtered if t_f >= grid_start])
    return EstimationFloor(
        mean_abs_error=math.sqrt(2.0 / math.pi) * np.sqrt(variances).mean(axis=0),
        rms_error=np.sqrt(variances.mean(axis=0)),
        filtered_rms_error=np.sqrt(filtered_tail.mean(axis=0)),
        drag=drag)


def scenario_estimation_floor(scenario, relative_speed: float, **overrides) -> EstimationFloor:
    """``position_estimation_floor`` for a scenario's position sensor, Gauss-Markov current and
    vehicle; ``overrides`` replace any of its keyword arguments (e.g. ``sample_period``).
    Raises ValueError if the scenario has no position sensor or no Gauss-Markov current."""
    position = scenario.pose_sensors.position
    if not position.enabled and not {"sample_period", "noise_std"} <= set(overrides):
        raise ValueError(f"scenario {scenario.name!r}: pose_sensors.position is not enabled (the "
                         "exact pose has no estimation floor); give sample_period and noise_std")
    if scenario.current.kind != "gauss_markov":
        raise ValueError(f"scenario {scenario.name!r}: current.kind {scenario.current.kind!r}: the "
                         "floor models the Gauss-Markov current of Eq. 36 only")
    current = scenario.current.gauss_markov
    variance = current.noise_variance
    if current.noise_variance_is_intensity:
        variance = current.noise_variance / current.sampling_period
    vehicle = scenario.vehicle
    if (vehicle.added_mass_surge != vehicle.added_mass_sway
            or vehicle.linear_drag_surge != vehicle.linear_drag_sway
            or vehicle.quadratic_drag_surge != vehicle.quadratic_drag_sway):
        raise ValueError(f"scenario {scenario.name!r}: surge and sway differ; the floor's "
                         "linearisation assumes they are alike (as ODIN's are)")
    noise = position.noise_std[0] if position.noise_std else 0.0
    if position.noise_std and len(set(position.noise_std)) > 1 and "noise_std" not in overrides:
        raise ValueError(f"scenario {scenario.name!r}: pose_sensors.position.noise_std "
                         f"{position.noise_std} differs between x and y; the floor's model is "
                         "isotropic (give noise_std)")
    arguments = dict(
        sample_period=position.sample_period, latency=position.latency, noise_std=noise,
        mu=current.mu, noise_period=current.sampling_period, noise_variance=variance,
        direction=current.direction, mass=vehicle.mass + vehicle.added_mass_surge,
        linear_drag=vehicle.linear_drag_surge, quadratic_drag=vehicle.quadratic_drag_surge,
        relative_speed=relative_speed)
    unknown = set(overrides) - set(arguments) - {"horizon", "samples_per_period"}
    if unknown:
        raise ValueError(f"unknown floor argument(s) {sorted(unknown)}")
    arguments.update(overrides)
    return position_estimation_floor(**arguments)
