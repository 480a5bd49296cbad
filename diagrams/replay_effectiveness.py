"""Replay the thruster-effectiveness estimator over runs, fast, to tune it or count false flags.

Where nothing reads the estimator's output (the paper's sat(B^+ tau) allocation, the observer
told the command), the estimator does not change the run, so stepping its discrete update
(``ThrusterEffectivenessEstimator.step``) over a run's logged command and pose gives exactly the
estimates it would have given in the diagram. A run without the estimator costs a fraction of
one with it, and one run serves every estimator setting. Refused where a replay would not be
the run: the estimate fed back (``allocation_kind: fault_aware`` or
``observer_uses_estimated_effectiveness``), or the estimator's inputs not in the log (pose
sensors or the observer's pose estimate: the log holds the true pose; thruster dynamics: the
log holds the command, not the lagged thrust the estimator reads), or a log period other than
the estimator's period.

For each seed: the run's flags (thruster @ s), the largest k_hat of a healthy thruster from
5 s, and for a faulty one the largest |k_hat - k| from 30 s; then how many runs raised a flag on
a thruster that was healthy at the time. Usage:

    PYTHONPATH=. python diagrams/replay_effectiveness.py paper-no-fault --seeds 0-99 \\
        [--set initial_loss_std=0.1] [--duration 60]
"""

import argparse
import dataclasses
import sys

import numpy as np

from auv_drake.blocks.thruster_effectiveness import ThrusterEffectivenessEstimator
from auv_drake.campaigns.spec import parse_seeds, parse_value
from auv_drake.simulation.metrics import fault_flag_events
from auv_drake.simulation.run import run_scenario
from auv_drake.simulation.scenario import load_scenario


def estimator_config(base, settings):
    """The scenario's estimator config, enabled, with ``settings`` (FIELD=VALUE strings) applied;
    a value is read as ``auv-drake sweep --set`` reads one (a YAML scalar or flow list)."""
    overrides = {}
    fields = {field.name for field in dataclasses.fields(base)} - {"enabled"}
    for setting in settings:
        key, separator, text = setting.partition("=")
        if not separator or key not in fields:
            raise ValueError(f"--set {setting!r}: expected FIELD=VALUE with FIELD one of "
                             f"{sorted(fields)}")
        overrides[key] = parse_value(text)
    config = dataclasses.replace(base, enabled=True, **overrides)
    config.validate()
    return config


def replay_refusal(scenario, config) -> str:
    """Why replaying ``config`` over ``scenario``'s logs would not be its run ("" if it would)."""
    if scenario.allocation_kind != "pseudo_inverse" or (
            scenario.observer_uses_estimated_effectiveness):
        return ("the scenario feeds the estimate back (allocation_kind: fault_aware or "
                "observer_uses_estimated_effectiveness)")
    sensors = scenario.pose_sensors
    if sensors.position.enabled or sensors.heading.enabled or (
            scenario.pose_source() == "estimate"):
        return ("the estimator reads a measured or estimated pose (pose sensors on, or the "
                "observer's pose estimate), the log holds the true pose")
    if scenario.thruster_dynamics.enabled:
        return ("the estimator reads the thrusters' lagged thrust (thruster_dynamics on), the "
                "log holds the command")
    if abs(scenario.log_period - config.period) > 1e-12:
        return (f"scenario.log_period ({scenario.log_period} s) differs from the estimator's "
                f"period ({config.period} s)")
    return ""


def replay(estimator, log):
    """k_hat and the fault flags (samples x 4 each) of ``estimator`` over ``log``: its update
    at t_k reads the command held before t_k, which the log holds at t_k."""
    state = estimator.initial_state()
    estimates = np.zeros((len(log["t"]), 4))
    flags = np.zeros((len(log["t"]), 4))
    for k, t in enumerate(log["t"]):
        state = estimator.step(state, t, log["thrust_command"][k], log["state"][k, :3],
                               log["world_velocity_estimate"][k])
        estimates[k] = estimator.estimate_of(state)
        flags[k] = estimator.flags_of(state)
    return estimates, flags


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", help="built-in name or YAML file (estimator fed nowhere)")
    parser.add_argument("--seeds", default="0", help="e.g. 0-99 or 0,3,7")
    parser.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                        help="an effectiveness_estimator field for the replay (repeatable)")
    parser.add_argument("--duration", type=float, default=None, help="override, s")
    args = parser.parse_args(argv)
    try:
        scenario = load_scenario(args.scenario)
        seeds = parse_seeds(args.seeds)
        config = estimator_config(scenario.effectiveness_estimator, args.set)
    except ValueError as error:
        parser.error(str(error))
    if args.duration is not None:
        scenario.duration = args.duration
    try:
        scenario.validate()
    except ValueError as error:
        parser.error(str(error))
    refusal = replay_refusal(scenario, config)
    if refusal:
        parser.error(f"{refusal}: a replay would not be the run")
    scenario.effectiveness_estimator = dataclasses.replace(config, enabled=False)
    false_flags, replayed = 0, 0
    for seed in seeds:
        scenario.seed = seed
        result = run_scenario(scenario)
        if result.status != "ok":
            print(f"seed {seed}: run {result.status}: {result.message}")
            continue
        replayed += 1
        log = result.log
        estimator = ThrusterEffectivenessEstimator(scenario.vehicle, config)
        estimates, flags = replay(estimator, log)
        t, truth = log["t"], log["effectiveness_loss"]
        raised = fault_flag_events(t, flags)
        false = [event for event in raised
                 if truth[np.searchsorted(t, event["time"] - 1e-9), event["thruster"] - 1] == 0.0]
        false_flags += bool(false)
        healthy = (truth == 0.0) & (t[:, None] >= 5.0)
        late = (truth > 0.0) & (t[:, None] >= 30.0)
        worst_healthy = np.max(np.where(healthy, estimates, 0.0))
        worst_faulty = np.max(np.where(late, np.abs(estimates - truth), 0.0))
        text = ", ".join(f"{e['thruster']} @ {e['time']:.2f}" for e in raised) or "none"
        print(f"seed {seed}: flags {text}; max k_hat healthy from 5 s {worst_healthy:.3f}; "
              f"max |k_hat - k| faulty from 30 s {worst_faulty:.3f}", flush=True)
    print(f"{false_flags} of {replayed} replayed runs raised a flag on a healthy thruster"
          + (f" ({len(seeds) - replayed} runs not ok, not replayed)"
             if replayed < len(seeds) else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
