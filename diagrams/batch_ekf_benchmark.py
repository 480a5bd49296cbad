"""Cost of one N-vehicle ExtendedKalmanFilter update (and of its pose/velocity outputs) against N.

    python diagrams/batch_ekf_benchmark.py [--preset acoustic_10hz] [--batch-sizes 1,50,500]
        [--steps 100]

Drives the block with every vehicle's fixes at the preset's sensor clocks (no dropouts: every
vehicle corrects and replays at each delivery) and a random thrust, calling the periodic update
directly (as tests/test_batch_ekf.py does), then the two extrapolated outputs; prints the mean
wall time per update, per vehicle-update, and the single ExtendedKalmanFilter's per update, and
apart from it the time of the discrete state's two copies around the update (here through
pydrake's SetFrom / SetDiscreteState; the simulator makes them in C++).
"""

import argparse
import os
import time

import numpy as np

from auv_drake.blocks.ekf import ExtendedKalmanFilter
from auv_drake.model.vehicle import VehicleConfig
from auv_drake.simulation.scenario import load_scenario

SCENARIOS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "scenarios")


def drive(system, batch_size, params, sensors, steps, seed=0):
    """Mean seconds per update (+ output evaluation) over ``steps`` updates."""
    rng = np.random.default_rng(seed)
    context = system.CreateDefaultContext()
    if system.HasInputPort("active"):
        system.GetInputPort("active").FixValue(context, np.ones(batch_size))
    phase = rng.uniform(0, 2 * np.pi, batch_size)
    h = params.prediction_period
    discrete_state = system.AllocateDiscreteVariables()
    elapsed = copying = 0.0
    for k in range(steps):
        t = k * h
        for name, components in (("position", [0, 1]), ("heading", [2])):
            channel = getattr(sensors, name)
            count = max(0, int(np.floor((t - channel.latency) / channel.sample_period + 1e-9)) + 1)
            taken = (count - 1) * channel.sample_period if count else 0.0
            pose = np.stack([2 * np.sin(0.4 * taken + phase), np.cos(0.8 * taken + phase),
                             0.3 * taken + phase], axis=1)[:, components]
            system.GetInputPort(f"{name}_measurement").FixValue(context, pose.ravel())
            system.GetInputPort(f"{name}_time").FixValue(context, np.full(batch_size, taken))
            system.GetInputPort(f"{name}_count").FixValue(context,
                                                          np.full(batch_size, float(count)))
        system.GetInputPort("thrust_command").FixValue(context,
                                                       rng.uniform(-60, 60, 4 * batch_size))
        context.SetTime(t)
        start = time.perf_counter()
        discrete_state.SetFrom(context.get_discrete_state())  # as Drake pre-initialises it
        copied = time.perf_counter()
        system._update(context, discrete_state)
        updated = time.perf_counter()
        context.SetDiscreteState(discrete_state)
        written = time.perf_counter()
        system.GetOutputPort("pose_estimate").Eval(context)
        system.GetOutputPort("world_velocity_estimate").Eval(context)
        elapsed += (updated - copied) + (time.perf_counter() - written)
        copying += (copied - start) + (written - updated)
    return elapsed / steps, copying / steps


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="acoustic_10hz")
    parser.add_argument("--batch-sizes", default="1,50,500")
    parser.add_argument("--steps", type=int, default=100)
    args = parser.parse_args()
    scenario = load_scenario(os.path.join(SCENARIOS, f"{args.preset}.yaml"))
    params, sensors, vehicle = scenario.ekf, scenario.pose_sensors, VehicleConfig()
    single, _ = drive(ExtendedKalmanFilter(vehicle, params), 1, params, sensors, args.steps)
    print(f"{args.preset}: {params.state_size()} states; single ExtendedKalmanFilter "
          f"{single * 1e3:.2f} ms per update (update + pose and velocity outputs)")
    for batch_size in (int(size) for size in args.batch_sizes.split(",")):
        cost, copying = drive(ExtendedKalmanFilter(vehicle, params, batch_size=batch_size),
                              batch_size, params, sensors, args.steps)
        print(f"N = {batch_size:5d}: {cost * 1e3:8.2f} ms per update, "
              f"{cost / batch_size * 1e6:8.1f} us per vehicle-update "
              f"({single / (cost / batch_size):.1f}x the single filter's rate); the state's two "
              f"copies (Drake's, not timed above) {copying * 1e3:.2f} ms")


if __name__ == "__main__":
    main()
