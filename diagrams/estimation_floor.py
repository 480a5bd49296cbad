"""The position-estimation floor of a scenario's position sensor: the smallest mean |x - x_ref|
any causal estimator and controller can reach on the linearised model under the scenario's
Gauss-Markov current (``auv_drake.model.estimation_floor``: the Kalman filter that knows that
model, the current's statistics and its direction exactly; not a proven bound for the nonlinear
loop, see there).

    python diagrams/estimation_floor.py                                   # acoustic_10hz.yaml
    python diagrams/estimation_floor.py diagrams/scenarios/tank_mocap.yaml
    python diagrams/estimation_floor.py --rates 1,2,5,10,20,50,100 --noises 0.001,0.01,0.05

Prints the floor at each linearisation speed |u_r| along a body axis (the drag slope
d = d_lin + 2 d_quad |u_r|), and with ``--rates``/``--noises`` a grid of the floor against the
fix's rate and noise (no latency, as ``diagrams/frontier.py`` varies them). Mean abs floors are
in mm.
"""

import argparse
import math
import os
import sys

from auv_drake.model.estimation_floor import scenario_estimation_floor
from auv_drake.simulation.scenario import load_scenario


def _floats(text, minimum=0.0, strict=True):
    """A comma-separated list of finite numbers above ``minimum`` (at or above it unless
    ``strict``), or an argparse error (argparse names the option)."""
    items = text.split(",")
    try:
        values = [float(item) for item in items]
    except ValueError:
        raise argparse.ArgumentTypeError(f"a comma-separated list of numbers, got {text!r}")
    bound = "> " if strict else ">= "
    for value in values:
        if not math.isfinite(value) or value < minimum or (strict and value == minimum):
            raise argparse.ArgumentTypeError(
                f"every value must be finite and {bound}{minimum:g}, got {text!r}")
    return values


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("scenario", nargs="?", default=os.path.join(
        os.path.dirname(__file__), "scenarios", "acoustic_10hz.yaml"))
    parser.add_argument("--relative-speeds", default="0.25,0.5,0.75",
                        type=lambda text: _floats(text, strict=False),
                        help="relative speeds |u_r| along a body axis at which the drag is "
                             "linearised, m/s (default 0.25,0.5,0.75; the grid uses the middle "
                             "one)")
    parser.add_argument("--rates", type=_floats,
                        help="fix rates, Hz, for the grid (no latency)")
    parser.add_argument("--noises", type=_floats,
                        help="fix noise standard deviations, m, for the grid")
    args = parser.parse_args(argv)
    try:
        scenario = load_scenario(args.scenario)
        position = scenario.pose_sensors.position
        floors = [scenario_estimation_floor(scenario, speed) for speed in args.relative_speeds]
        grid = None
        if args.rates or args.noises:  # computed before anything is printed
            rates = args.rates or [1.0 / position.sample_period]
            noises = args.noises or [position.noise_std[0]]
            grid_speed = sorted(args.relative_speeds)[(len(args.relative_speeds) - 1) // 2]
            grid = [[scenario_estimation_floor(scenario, grid_speed, sample_period=1.0 / rate,
                                               noise_std=noise, latency=0.0)
                     for rate in rates] for noise in noises]
        print(f"{scenario.name}: position fix every {position.sample_period:g} s, "
              f"{position.latency:g} s latency, noise {position.noise_std} m; current mu = "
              f"{scenario.current.gauss_markov.mu:g} 1/s")
        print(f"  {'|u_r| m/s':>10s} {'drag N s/m':>11s} {'floor mean|e| x, y mm':>22s} "
              f"{'RMS x mm':>9s} {'RMS at fix mm':>14s}")
        for speed, floor in zip(args.relative_speeds, floors):
            print(f"  {speed:10.2f} {floor.drag:11.1f} "
                  f"{1e3 * floor.mean_abs_error[0]:10.2f}, {1e3 * floor.mean_abs_error[1]:9.2f} "
                  f"{1e3 * floor.rms_error[0]:9.2f} {1e3 * floor.filtered_rms_error[0]:14.2f}")
        if grid is not None:
            print(f"\nfloor mean|e| x, mm, no latency, |u_r| = {grid_speed:g} m/s")
            print("  " + f"{'noise m':>8s}" + "".join(f"{rate:>8g} Hz" for rate in rates))
            for noise, cells in zip(noises, grid):
                print("  " + f"{noise:8g}" + "".join(
                    f"{1e3 * cell.mean_abs_error[0]:11.2f}" for cell in cells))
    except (OSError, ValueError) as error:
        print(f"estimation_floor: {error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
