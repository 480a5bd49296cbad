"""Tests of the sampled observer's discrete LMI design, checked independently in numpy."""

import json
import math

import numpy as np
import pytest

from auv_drake.model.sampled_observer_lmi import (
    SampledObserverDesignError,
    check_sampled_observer_gains,
    design_sampled_observer_gains,
    format_report,
)
from auv_drake.model.seeding import seeded_generator

CASES = [  # (h, latency, noise std, decay rate, position weight)
    (0.1, 0.1, 0.02, 2.0, 0.0),
    (0.01, 0.01, 0.001, 5.0, 0.0),
    (0.1, 0.1, 0.02, 2.0, 1.0),
]


def _matrices(K, h):
    """Written here again, independent of the module: A_d, C and the two closed loops."""
    A_d = np.array([[1.0, h], [0.0, 1.0]])
    C = np.array([[1.0, 0.0]])
    K = np.asarray(K, dtype=float).reshape(2, 1)
    injection = np.eye(2) - K @ C
    return A_d, C, K, A_d @ injection, injection @ A_d


def _performance(latency, position_weight):
    Phi = np.array([[1.0, latency], [0.0, 1.0]])
    return (np.vstack([position_weight * Phi[0], Phi[1]]) if position_weight > 0
            else Phi[1:2])


@pytest.fixture(scope="module", params=CASES, ids=lambda case: f"h{case[0]}-w{case[4]}")
def case(request):
    h, latency, noise, rate, weight = request.param
    design = design_sampled_observer_gains(h, latency, noise, rate, position_weight=weight)
    return request.param, design


def test_certificate_holds_in_numpy(case):
    (h, latency, noise, rate, weight), design = case
    A_d, C, K, A_prior, A_post = _matrices(design.K, h)
    P = np.array(design.P)
    alpha = math.exp(-rate * h)
    assert design.alpha == pytest.approx(alpha, rel=1e-12)
    assert np.all(np.linalg.eigvalsh(P) > 0)
    # Decay LMI (a): [[alpha^2 P, A^T P], [P A, P]] >= 0, A = (I - K C) A_d.
    decay = np.block([[alpha**2 * P, A_post.T @ P], [P @ A_post, P]])
    assert np.linalg.eigvalsh(0.5 * (decay + decay.T))[0] >= 0
    # Both forms of the closed loop have spectral radius <= alpha.
    for A in (A_prior, A_post):
        assert np.max(np.abs(np.linalg.eigvals(A))) <= alpha
    # Bounded-real LMI (b) with B = -K, Cz = W Phi(L), gamma = the reported noise gain.
    Cz = _performance(latency, weight)
    q = Cz.shape[0]
    gamma = design.noise_gain
    brl = np.block([
        [P, P @ A_post, -P @ K, np.zeros((2, q))],
        [A_post.T @ P, P, np.zeros((2, 1)), Cz.T],
        [-K.T @ P, np.zeros((1, 2)), np.array([[gamma**2]]), np.zeros((1, q))],
        [np.zeros((q, 2)), Cz, np.zeros((q, 1)), np.eye(q)]])
    assert np.linalg.eigvalsh(0.5 * (brl + brl.T))[0] >= 0
    # The module's own check agrees.
    assert check_sampled_observer_gains(design.K, design.P, h, alpha, gamma, latency,
                                        weight).feasible
    # And the guaranteed rate is at least the requested one (to the solve's tightening).
    assert design.guaranteed_decay_rate >= rate * (1 - 1e-6)
    assert design.spectral_decay_rate >= design.guaranteed_decay_rate


def test_noise_gain_is_the_hinf_norm_and_bounds_simulated_l2_gain(case):
    (h, latency, noise, rate, weight), design = case
    A_d, C, K, A_prior, A_post = _matrices(design.K, h)
    Cz = _performance(latency, weight)
    gamma = design.noise_gain
    # H-infinity norm on a fine frequency grid (vectorised 2x2 solves): below gamma (gamma is
    # certified with the P of the decay constraint too, so it is an upper bound, not the norm).
    omegas = np.linspace(0.0, math.pi, 20001)
    resolvent = np.exp(1j * omegas)[:, None, None] * np.eye(2) - A_post
    responses = Cz @ np.linalg.solve(resolvent, np.broadcast_to(-K, (omegas.size, 2, 1)))
    norms = np.linalg.norm(responses, ord=2, axis=(1, 2))
    peak, peak_omega = float(np.max(norms)), float(omegas[np.argmax(norms)])
    assert peak <= gamma
    assert design.noise_gain_actual == pytest.approx(peak, rel=1e-4)

    def l2_ratio(noise_sequence):
        # The predictor form of the brief: e_{k+1} = A_d (I - K C) e_k - A_d K n_k, and the
        # delivered error z_k = W Phi(L) e_k^+ with e_k^+ = (I - K C) e_k - K n_k.
        e = np.zeros((2, 1))
        z_energy = 0.0
        for n in noise_sequence:
            posterior = (np.eye(2) - K @ C) @ e - K * n
            z_energy += float(np.sum((Cz @ posterior) ** 2))
            e = A_d @ posterior
        return math.sqrt(z_energy / float(np.sum(np.square(noise_sequence))))

    rng = seeded_generator(12, 1)
    for _ in range(5):
        assert l2_ratio(rng.standard_normal(400)) <= gamma
    # A sinusoid at the peak frequency, long enough, nearly reaches the actual l2 gain.
    k = np.arange(4000)
    assert 0.97 * peak <= l2_ratio(np.cos(peak_omega * k)) <= peak * (1 + 1e-6)


def test_velocity_error_rms_matches_a_monte_carlo_run():
    h, noise = 0.1, 0.02
    design = design_sampled_observer_gains(h, 0.1, noise, 2.0)
    A_d, C, K, _, _ = _matrices(design.K, h)
    rng = seeded_generator(12, 2)
    e = np.zeros((2, 1))
    velocity_errors = []
    for k in range(60000):
        posterior = (np.eye(2) - K @ C) @ e - K * (noise * rng.standard_normal())
        if k > 200:
            velocity_errors.append(posterior[1, 0])
        e = A_d @ posterior
    measured = float(np.sqrt(np.mean(np.square(velocity_errors))))
    assert measured == pytest.approx(design.velocity_error_rms, rel=0.03)
    assert design.velocity_error_rms <= design.velocity_error_rms_bound
    assert design.velocity_error_rms_bound == pytest.approx(design.noise_gain * noise)


def test_faster_decay_costs_noise_gain():
    gammas = [design_sampled_observer_gains(0.1, 0.1, 0.02, rate).noise_gain
              for rate in (1.0, 2.0, 5.0)]
    assert gammas[0] < gammas[1] < gammas[2]


@pytest.mark.slow
def test_gain_bound_binding_is_named():
    with pytest.raises(SampledObserverDesignError, match=r"gain bound \|K\| <= 2 \(c\)") as info:
        design_sampled_observer_gains(0.1, 0.1, 0.02, decay_rate=10.0, max_gain=2.0)
    assert "decay constraint (a) reaches" in str(info.value)
    # A feasible bound is met (|K| <= max_gain).
    design = design_sampled_observer_gains(0.1, 0.1, 0.02, decay_rate=1.0, max_gain=2.0)
    assert np.linalg.norm(design.K) <= 2.0


def test_noise_gain_bound_is_named():
    with pytest.raises(SampledObserverDesignError, match=r"noise gain bound \(b\)"):
        design_sampled_observer_gains(0.1, 0.1, 0.02, decay_rate=5.0, max_noise_gain=1.0)


def test_decay_too_fast_for_the_sample_period_is_named():
    with pytest.raises(SampledObserverDesignError, match=r"decay constraint \(a\) infeasible"):
        design_sampled_observer_gains(0.1, 0.0, 0.02, decay_rate=1000.0)


@pytest.mark.parametrize("argument, value", [
    ("sample_period", 0.0), ("latency", -0.1), ("noise_std", -1.0), ("decay_rate", 0.0),
    ("max_gain", -1.0)])
def test_bad_arguments_name_the_argument(argument, value):
    kwargs = dict(sample_period=0.1, latency=0.0, noise_std=0.01, decay_rate=1.0)
    kwargs[argument] = value
    with pytest.raises(ValueError, match=argument):
        design_sampled_observer_gains(**kwargs)


def test_check_rejects_a_wrong_certificate():
    design = design_sampled_observer_gains(0.1, 0.1, 0.02, 2.0)
    alpha = design.alpha
    # The right K and P but a gamma below the true noise gain: (b) fails.
    check = check_sampled_observer_gains(design.K, design.P, 0.1, alpha, 0.9 * design.noise_gain)
    assert check.failures == ["bounded-real LMI (b) not positive semidefinite"]
    # A faster decay than certified: spectral radius and (a) fail.
    check = check_sampled_observer_gains(design.K, design.P, 0.1, 0.5 * alpha, design.noise_gain)
    assert "spectral radius above alpha" in check.failures
    assert "decay LMI (a) not positive semidefinite" in check.failures


def test_format_report_names_the_numbers():
    design = design_sampled_observer_gains(0.1, 0.1, 0.02, 2.0)
    text = format_report(design)
    assert f"{design.K[0]:.6g}" in text and f"{design.K[1]:.6g}" in text
    assert f"{design.noise_gain:.6g}" in text
    assert "guaranteed" in text


def test_cli_prints_the_report_and_fails_on_infeasible(capsys):
    from auv_drake.cli import main

    assert main(["observer-design", "--sample-period", "0.1", "--latency", "0.1", "--noise",
                 "0.02", "--decay-rate", "2"]) == 0
    design = design_sampled_observer_gains(0.1, 0.1, 0.02, 2.0)
    assert capsys.readouterr().out.strip() == format_report(design)
    assert main(["observer-design", "--sample-period", "0.1", "--decay-rate", "10",
                 "--max-gain", "2"]) == 1
    assert "gain bound" in capsys.readouterr().out


def test_a_noise_gain_failure_is_not_blamed_on_the_decay_rate(monkeypatch, capsys):
    """When no solver certifies the noise-gain LMI (b) while the decay constraint (a) alone
    holds, the message names (b) and what each solver answered, not the decay rate. The
    failure is forced (every solve of (b) refused), so the test does not hang on one solver's
    residuals."""
    from auv_drake.cli import main
    from auv_drake.model import sampled_observer_lmi

    real_solve = sampled_observer_lmi._Problem.solve

    def refuse_the_noise_gain(self, alpha, solvers, accept=None):
        if self.g is None:
            return real_solve(self, alpha, solvers, accept)
        self.attempts = [f"{solver}: infeasible" for solver in solvers]
        return None

    monkeypatch.setattr(sampled_observer_lmi._Problem, "solve", refuse_the_noise_gain)
    with pytest.raises(SampledObserverDesignError) as error:
        design_sampled_observer_gains(0.1, 0.0, 1.0, 1.0, position_weight=1e6)
    message = str(error.value)
    assert "noise gain (b)" in message and "position_weight = 1e+06" in message, message
    assert "decay constraint (a) infeasible" not in message
    assert "solvers tried: CLARABEL: infeasible; SCS: infeasible" in message, message
    # --json keeps printing JSON when the design fails.
    assert main(["observer-design", "--sample-period", "0.1", "--position-weight", "1e6",
                 "--json"]) == 1
    output = json.loads(capsys.readouterr().out)
    assert output["designed"] is None and "noise gain (b)" in output["design_error"]


def test_a_badly_scaled_noise_gain_lmi_is_certified_or_refused_by_name():
    """position_weight 1e6 at 0.1 s scales LMI (b) badly: depending on the solver version the
    design is certified or refused. Either way a returned design passes the numpy check and a
    refusal names (b) and the solvers tried."""
    try:
        design = design_sampled_observer_gains(0.1, 0.0, 1.0, 1.0, position_weight=1e6)
    except SampledObserverDesignError as error:
        message = str(error.value)
        assert "noise gain (b)" in message and "solvers tried: CLARABEL" in message, message
        assert "decay constraint (a) infeasible" not in message
    else:
        check = check_sampled_observer_gains(design.K, np.array(design.P), 0.1, design.alpha,
                                             design.noise_gain, 0.0, 1e6)
        assert check.feasible, check.failure


def test_an_answer_failing_the_numpy_check_is_retried_with_the_next_solver(monkeypatch):
    """The first solver's answer is spoiled (its gains negated): the design must come from
    the second solver, and the spoiled answer must be named when every solver is spoiled."""
    from auv_drake.model import sampled_observer_lmi

    real_solve = sampled_observer_lmi._Problem.solve
    answers_to_spoil = [0]

    def spoil(self, alpha, solvers, accept=None):
        def spoiling_accept(K, P, gamma):
            if self.g is not None and answers_to_spoil[0] > 0:
                answers_to_spoil[0] -= 1
                K = -K
            return accept(K, P, gamma)
        return real_solve(self, alpha, solvers, spoiling_accept if accept else None)

    monkeypatch.setattr(sampled_observer_lmi._Problem, "solve", spoil)
    answers_to_spoil[0] = 1
    design = design_sampled_observer_gains(0.1, 0.1, 0.02, 2.0)
    assert design.solver == "SCS"
    answers_to_spoil[0] = 2
    with pytest.raises(SampledObserverDesignError, match=r"CLARABEL: answer failed the numpy "
                                                         r"check .*SCS: answer failed"):
        design_sampled_observer_gains(0.1, 0.1, 0.02, 2.0)
