"""The divergence check (``batch_monitor.divergence_codes``): one function for the single run's
monitor after every step and the batch's at every sample, the first failing check winning."""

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
