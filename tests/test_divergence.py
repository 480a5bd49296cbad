"""The divergence check (``batch_monitor.divergence_codes``): one function for the single run's
monitor after every step and the batch's at every sample, the first failing check winning."""

import math

import numpy as np

from auv_drake.simulation.batch_monitor import divergence_codes, divergence_words
from auv_drake.simulation.run import DivergenceLimits

LIMITS = DivergenceLimits(max_position=10.0, max_speed=2.0, max_yaw_rate=1.0, max_force=50.0)


def test_each_check_by_hand_and_the_first_failing_one_wins():
    fine = [1.0, 2.0, 0.3, 0.5, -0.5, 0.1]
    states = np.array([
        fine,
        [np.nan, 0.0, 0.0, 0.0, 0.0, 0.0],       # 1: not finite (the far position too)
        [8.0, 7.0, 0.0, 0.0, 0.0, 0.0],          # 2: hypot(8, 7) = 10.6 m > 10 m
        [8.0, 7.0, 0.0, 3.0, 0.0, 5.0],          # 2 before 3 and 4
        [0.0, 0.0, 0.0, 0.0, -2.5, 5.0],         # 3: |v| > 2 m/s, before 4
        [0.0, 0.0, 0.0, 0.0, 0.0, -1.5],         # 4: |r| > 1 rad/s
        fine,                                    # 5: the force
        fine,                                    # 5: a force that is not finite
    ])
    forces = np.zeros((len(states), 3))
    forces[1] = forces[2] = np.inf              # state checks come first
    forces[6] = [0.0, -60.0, 0.0]
    forces[7] = [np.nan, 0.0, 0.0]
    np.testing.assert_array_equal(divergence_codes(states, forces, LIMITS),
                                  [0, 1, 2, 2, 3, 4, 5, 5])
    # One vehicle (the single run's call): the same code and words.
    assert divergence_codes(states[4:5], forces[4:5], LIMITS).tolist() == [3]
    assert divergence_words(3, states[4], LIMITS) == (
        "plant.state (u, v)", "exceeds 2.0 m/s: (0, -2.5)")
    assert divergence_words(5, forces[6], LIMITS)[0] == "controller.generalized_force"
    # Without bounds only what is not finite diverges (an infinite force too).
    unbounded = DivergenceLimits(max_position=np.inf, max_speed=np.inf, max_yaw_rate=np.inf,
                                 max_force=np.inf)
    forces[2] = [1e300, 0.0, 0.0]
    forces[3] = [0.0, -np.inf, 0.0]
    np.testing.assert_array_equal(divergence_codes(states, forces, unbounded),
                                  [0, 1, 0, 5, 0, 0, 0, 5])


def test_the_one_vehicle_screen_agrees_with_the_full_check_on_random_and_edge_states():
    # The single run's check passes a state well inside every bound without the array test;
    # it must give the full check's code on every state, near the bounds and beyond them.
    from auv_drake.simulation import batch_monitor
    from auv_drake.simulation.run import DivergenceLimits

    rng = np.random.default_rng(7)
    for limits in (DivergenceLimits(), DivergenceLimits(max_position=1.0, max_force=math.inf)):
        scales = np.array([limits.max_position, limits.max_position, 10.0, limits.max_speed,
                           limits.max_speed, limits.max_yaw_rate])
        states = rng.uniform(-1.2, 1.2, (4000, 6)) * np.where(np.isfinite(scales), scales, 1e3)
        forces = rng.uniform(-1.2, 1.2, (4000, 3)) * min(limits.max_force, 1e7)
        states[::97, 2] = np.nan
        forces[::89, 1] = math.inf
        states[::83, 0] = states[::83, 1] = 0.7071 * limits.max_position
        for state, force in zip(states, forces):
            state, force = state[None, :], force[None, :]
            full = batch_monitor.divergence_codes(np.vstack([state, state]),
                                                  np.vstack([force, force]), limits)[0]
            assert batch_monitor.divergence_codes(state, force, limits)[0] == full
