"""The ``auv-drake`` command.

Sub-commands::

    auv-drake run SCENARIO|FILE.yaml --out DIR   simulate, write figures, metrics, log, playback
    auv-drake scenarios                          list the built-in scenarios
    auv-drake plot DIR                           redraw the figures of a saved run
    auv-drake playback DIR                       replay a saved run (live or into HTML)
    auv-drake open-loop --out DIR                plant + current + faults + allocation, no control
    auv-drake linearize [--json]                 Drake Linearize at named operating points
    auv-drake observer-design [--json]           LMI check of the paper's gains and a new design
    auv-drake sweep SCENARIO... [--seeds 0-99] [--set KEY=V1,V2] [--scheduler ADDR] [--batch-size N]
                                                 campaign, one results table (auv_drake.campaigns)
    auv-drake compare SCENARIO... [--controllers a,b]
                                                 controllers x scenarios: table and bar plot

Exit status: 0 success, 2 bad input, 3 the simulation diverged (results are still written);
``run`` exits 0 for a "degraded" run too (its health is in metrics.json and on its last line) and
130 when interrupted (the results up to then are written). ``observer-design`` exits 1 when no
design meets the request. ``sweep`` and ``compare`` exit 0 when the campaign ran (diverged and
failed runs are rows of the table, not an exit status), 2 on bad input before any run (including
an ``--out`` another campaign holds or a single run's folder, or a ``--scheduler`` that is no
address or does not answer), 4 when the Dask scheduler or every Dask worker was lost, and 130
when interrupted; in both the finished runs are recorded, and rerunning resumes. SIGTERM stops any
command as Ctrl-C does, with exit status 143; a second Ctrl-C or SIGTERM while a command stops is
ignored (``auv_drake.campaigns.stopping``).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import sys

EXIT_BAD_INPUT = 2

#: The bounds of the numeric options (the configs' ranges, auv_drake.model.validation).
MAX_DURATION_S = 1e5
MAX_FORCE = 1e5
MAX_RATE = 1e3
MAX_FPS = 240.0


def _number_option(minimum=None, strict=False, maximum=None, strict_maximum=False):
    """An argparse ``type``: a finite float within the bounds (argparse then exits 2 with
    "argument --NAME: value must be ...")."""
    def parse(text):
        from auv_drake.model.validation import check_number
        from auv_drake.model.yaml_check import is_number_text
        if not is_number_text(text):
            raise argparse.ArgumentTypeError(f"not a number: {text!r}")
        value = float(text)
        try:
            return check_number("value", value, minimum, strict, maximum, strict_maximum)
        except ValueError as error:
            raise argparse.ArgumentTypeError(str(error)) from None
    return parse


def _integer_option(minimum=None, maximum=None):
    """An argparse ``type``: an integer within the bounds."""
    def parse(text):
        from auv_drake.model.yaml_check import is_integer_text
        if not is_integer_text(text):
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}")
        value = int(text)
        if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
            raise argparse.ArgumentTypeError(f"value must be in {minimum}..{maximum}, got {value}")
        return value
    return parse


#: Plain numbers without bounds (the commands check them, naming the option).
_FLOAT = _number_option()
_INTEGER = _integer_option()
_SEED = _integer_option(0, 2**32 - 1)
_PORT = _integer_option(1, 65535)
_DURATION = _number_option(0, strict=True, maximum=MAX_DURATION_S)


def _check_output_folder(option: str, folder: str) -> None:
    """Raise ValueError naming ``option`` unless ``folder`` is (or can be made) a folder a file
    can be written into; checked before any work, so a bad ``--out`` loses nothing."""
    from auv_drake.model.validation import check_writable_folder
    check_writable_folder(f"{option} {folder}", folder)


def _check_output_file(option: str, path: str) -> None:
    """Raise ValueError naming ``option`` unless ``path`` can be written as a file (not a
    folder, in a folder that exists or can be made and is writable)."""
    if os.path.isdir(path):
        raise ValueError(f"{option} {path}: is a folder, not a file to write")
    _check_output_folder(f"{option} {path}: its folder", os.path.dirname(os.path.abspath(path)))


def _vehicle_option(path):
    """The VehicleConfig of ``--parameters PATH`` (the defaults without it). PATH must be a
    YAML file: VehicleConfig.from_yaml also reads YAML text, which a mistyped path must not be
    taken for."""
    from auv_drake.model.vehicle import VehicleConfig
    import yaml

    from auv_drake.model.yaml_check import MAX_YAML_CHARACTERS, is_empty_yaml
    if path is None:
        return VehicleConfig()
    from auv_drake.model.validation import check_not_special_file
    check_not_special_file(f"--parameters {path}", path)
    if os.path.isdir(path):
        raise ValueError(f"--parameters {path}: is a folder, not a VehicleConfig YAML file")
    if not os.path.isfile(path):
        raise ValueError(f"--parameters {path}: no such file (expected a VehicleConfig YAML file)")
    try:
        with open(path, "rb") as handle:
            empty = is_empty_yaml(handle.read(MAX_YAML_CHARACTERS + 1).decode("utf-8"))
    except (OSError, UnicodeError, ValueError, yaml.YAMLError):
        empty = False   # from_yaml says what is wrong with it
    if empty:
        # from_yaml takes an empty file for the defaults but refuses one of only comments.
        print(f"auv-drake: note: --parameters {path} sets nothing (empty or only comments): "
              "the default vehicle", file=sys.stderr)
        return VehicleConfig()
    return VehicleConfig.from_yaml(path)
EXIT_DIVERGED = 3
#: A campaign stopped because its Dask scheduler or all its workers were lost (finished runs are
#: recorded; rerun to resume).
EXIT_WORKERS_LOST = 4
#: Stopped by Ctrl-C: a campaign (its finished runs are recorded; rerun to resume) or a run (the
#: results up to then are written, status "interrupted"). SIGTERM does the same and exits 143
#: (128 + the signal's number: ``auv_drake.campaigns.stopping.exit_status``).
EXIT_INTERRUPTED = 130


def _cmd_run(args) -> int:
    from auv_drake.campaigns import stopping
    from auv_drake.model.validation import excerpt
    from auv_drake.simulation.health import format_health
    from auv_drake.reporting.run_folder import check_run_folder, write_run
    from auv_drake.simulation.run import RunInterrupted, run_scenario
    from auv_drake.simulation.scenario import load_scenario, replaced_blocks_refusal

    notes = []
    scenario = load_scenario(args.scenario, notes=notes)
    refusal = replaced_blocks_refusal(scenario, args.scenario)
    if refusal:
        raise ValueError(refusal)
    for note in notes:
        print(f"auv-drake: note: {note}", file=sys.stderr)
    if args.seed is not None:
        scenario.seed = args.seed
    if args.duration is not None:
        scenario.duration = args.duration
    if args.blocks is not None:
        scenario.block_implementation = args.blocks
    scenario.validate()
    scenario.health.validate("scenario.health")
    out_dir = args.out or os.path.join("runs", scenario.name)
    # Before building: a bad --out must not be found after the whole simulation.
    earlier = check_run_folder(out_dir)
    if earlier:
        print(f"auv-drake: {out_dir} holds an earlier run; its files ({', '.join(earlier)}) "
              "will be replaced", file=sys.stderr)
    meshcat = visualization = None
    if args.meshcat:
        from auv_drake.viewer.live import closed_loop_visualization
        from auv_drake.viewer.server import start_meshcat
        meshcat = start_meshcat(port=args.meshcat_port)
        visualization = closed_loop_visualization(meshcat)
    print(f"auv-drake: running scenario {scenario.name!r} for {scenario.duration:g} s "
          f"(seed {scenario.seed}, {scenario.simulator.integration_scheme} "
          f"accuracy {scenario.simulator.accuracy:g}, {scenario.block_implementation} blocks) "
          f"-> {out_dir}", file=sys.stderr)
    try:
        result = run_scenario(scenario, progress_every=None if args.quiet else 5.0,
                              visualization=visualization,
                              real_time_rate=args.rate if args.meshcat else 0.0)
    except RunInterrupted as interrupted:
        result = interrupted.result
    except (OverflowError, MemoryError) as error:
        # Raised while the diagram was built (simulate_run keeps a block's own error as a
        # "diverged" run): a value the configs' checks let through is too large to build with.
        raise ValueError(
            f"scenario {scenario.name!r} could not be built: {type(error).__name__}: "
            f"{excerpt(str(error))[1:-1]} (a configuration value far too large? nothing was "
            "simulated or written)") from None
    except KeyboardInterrupt:
        # Outside AdvanceTo (simulate_run turns a Ctrl-C there into RunInterrupted): while the
        # diagram was built, or while the finished simulation's log and metrics were collected.
        print("auv-drake: interrupted while the diagram was built or the results were "
              "collected (not during the simulation); nothing written", file=sys.stderr)
        return EXIT_INTERRUPTED
    # Written whole: a Ctrl-C (or SIGTERM) while the files are written waits for the last one.
    with stopping.held(reraise=False):
        paths = write_run(result, out_dir, playback=not args.no_playback)
    metrics = result.metrics
    summary = {key: metrics.get(key) for key in (
        "status", "health", "health_reasons", "mean_abs_error", "std_error", "max_abs_error",
        "mean_abs_error_desired", "velocity_rms_error_relative_after_3s", "saturation_fraction",
        "real_time_factor")}
    print(json.dumps(summary, indent=2), flush=True)
    print("wrote: " + ", ".join(sorted(os.path.basename(p) for p in paths.values())),
          file=sys.stderr)
    health_line = format_health(metrics["health"], metrics["health_reasons"])
    if result.status != "ok":
        print(f"auv-drake: {result.message}; results up to then are in {out_dir}",
              file=sys.stderr)
        print(health_line, file=sys.stderr)
        return EXIT_INTERRUPTED if result.status == "interrupted" else EXIT_DIVERGED
    print(health_line, file=sys.stderr)
    if stopping.received() is not None:
        print(f"auv-drake: {stopping.stopped_by()} while the results were written; every one "
              f"is in {out_dir}", file=sys.stderr)
        return EXIT_INTERRUPTED
    if meshcat is not None and not args.quiet:
        from auv_drake.viewer.server import serve_until_interrupted
        serve_until_interrupted(meshcat)
    return 0


def _cmd_scenarios(args) -> int:
    from auv_drake.simulation.scenario import BUILTIN_SCENARIOS
    for name, factory in BUILTIN_SCENARIOS.items():
        print(f"{name:20s} {factory().description}")
    return 0


def _cmd_plot(args) -> int:
    from auv_drake.simulation.logs import FIGURE_LOG_KEYS, load_log
    from auv_drake.viewer.plots import write_paper_figures
    # Every array is checked before the first figure is written (nothing half-rewritten).
    log = load_log(args.run_dir, required=FIGURE_LOG_KEYS, finite=True)
    # RUN_DIR may be the log.npz itself: the figures then go beside it.
    out = args.out or (args.run_dir if os.path.isdir(args.run_dir)
                       else os.path.dirname(os.path.abspath(args.run_dir)))
    _check_output_folder("--out" if args.out else "the run folder", out)
    paths = write_paper_figures(log, out)
    print("\n".join(paths.values()))
    return 0


def _cmd_playback(args) -> int:
    from auv_drake.simulation.logs import load_log
    from auv_drake.viewer.playback import PLAYBACK_LOG_KEYS, replay_run
    # Checked here first: a non-finite heading would stop Drake's geometry with SystemExit.
    load_log(args.run_dir, required=PLAYBACK_LOG_KEYS, finite=True)
    if not args.live:
        folder = (args.run_dir if os.path.isdir(args.run_dir)
                  else os.path.dirname(os.path.abspath(args.run_dir)))
        _check_output_file("--out" if args.out else "the playback file",
                           args.out or os.path.join(folder, "playback.html"))
    replay_run(args.run_dir, live=args.live, out_html_path=args.out, rate=args.rate,
               port=args.port, frames_per_second=args.fps, wait=not args.no_wait)
    return 0


def _cmd_open_loop(args) -> int:
    import numpy as np
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

    from auv_drake.simulation.logs import logged_samples
    from auv_drake.blocks.faults import paper_fault
    from auv_drake.simulation.scenario import CurrentScenarioConfig, default_simulator_config
    from auv_drake.simulation.rigs import build_open_loop

    vehicle = _vehicle_option(args.parameters)
    _check_output_folder("--out", args.out)
    current = CurrentScenarioConfig(kind=args.current)
    current.gauss_markov = dataclasses.replace(current.gauss_markov, seed=args.seed)
    rig = build_open_loop(vehicle, np.asarray(args.force, dtype=float), current=current,
                          faults=[paper_fault()] if args.fault else [])
    simulator = Simulator(rig.diagram)
    config = default_simulator_config()
    config.integration_scheme = args.integrator
    config.accuracy = args.accuracy
    ApplySimulatorConfig(config, simulator)
    simulator.AdvanceTo(args.duration)
    log = logged_samples(rig.loggers, simulator.get_context())
    os.makedirs(args.out, exist_ok=True)
    np.savez_compressed(os.path.join(args.out, "open_loop_log.npz"), **log)
    integrator = simulator.get_integrator()
    summary = {
        "inputs": {"force": [float(v) for v in args.force], "duration_s": args.duration,
                   "current": args.current, "seed": args.seed, "fault": bool(args.fault),
                   "parameters": args.parameters},
        "final_state": [float(v) for v in log["state"][-1]],
        "integrator": {"scheme": args.integrator, "accuracy": args.accuracy,
                       "steps_taken": integrator.get_num_steps_taken(),
                       "derivative_evaluations": integrator.get_num_derivative_evaluations()},
    }
    with open(os.path.join(args.out, "open_loop_summary.json"), "w") as handle:
        json.dump(summary, handle, indent=2)
    print(json.dumps(summary, indent=2))
    return 0


def _cmd_linearize(args) -> int:
    from auv_drake.blocks.plant_linearization import OPERATING_POINT_NAMES
    from auv_drake.simulation.analysis import format_report, linearize_all, results_to_json

    vehicle = _vehicle_option(args.parameters)
    names = tuple(args.point) if args.point else OPERATING_POINT_NAMES
    results = linearize_all(vehicle, names)
    if args.json:
        sys.stdout.write(results_to_json(results) + "\n")
    else:
        sys.stdout.write(format_report(results))
    return 0


def _cmd_sampled_observer_design(args) -> int:
    """The multi-rate observer's per-axis gain for one sensor channel (discrete LMI: decay rate
    against the noise-to-estimation-error gain); exit 1 with the failing constraint if
    infeasible."""
    from auv_drake.model.sampled_observer_lmi import (
        SampledObserverDesignError,
        design_sampled_observer_gains,
        format_report,
    )

    if args.decay_rate is not None and not args.decay_rate > 0:
        raise ValueError(f"--decay-rate must be > 0 with --sample-period (the sampled design "
                         f"certifies a decay rate), got {args.decay_rate:g}")
    try:
        design = design_sampled_observer_gains(
            args.sample_period, args.latency, args.noise,
            1.0 if args.decay_rate is None else args.decay_rate, args.max_gain,
            position_weight=args.position_weight)
    except SampledObserverDesignError as error:
        # With --json, still JSON (as the continuous design's "design_error").
        print(json.dumps({"designed": None, "design_error": str(error)}, indent=2)
              if args.json else f"Design failed: {error}")
        return 1
    print(json.dumps(design.as_dict(), indent=2) if args.json else format_report(design))
    return 0


#: observer-design options that only one of its two designs reads (option -> attribute), and
#: their defaults (the parser's defaults are None, so that a given option can be told apart).
OBSERVER_DESIGN_ONLY_OPTIONS = {
    "--eps0": "eps0", "--sigma": "sigma", "--required-margin": "required_margin", "--T2": "T2",
    "--latency": "latency", "--noise": "noise", "--position-weight": "position_weight"}
SAMPLED_DESIGN_ONLY_OPTIONS = ("--latency", "--noise", "--position-weight")
OBSERVER_DESIGN_DEFAULTS = {"eps0": 1.0, "sigma": 0.5, "required_margin": 0.05, "T2": None,
                            "latency": 0.0, "noise": 0.0, "position_weight": 0.0}


def _cmd_observer_design(args) -> int:
    """Check the paper's gains, design a new set, print both; exit 1 if the design fails. With
    ``--sample-period``: the multi-rate observer's gain instead."""
    # Each design reads only its own options: one the other design's is refused, not ignored.
    chosen = [option for option, value in OBSERVER_DESIGN_ONLY_OPTIONS.items()
              if getattr(args, value) is not None]
    sampled_only = [option for option in chosen if option in SAMPLED_DESIGN_ONLY_OPTIONS]
    continuous_only = [option for option in chosen if option not in SAMPLED_DESIGN_ONLY_OPTIONS]
    if args.sample_period is not None and continuous_only:
        raise ValueError(f"observer-design: {', '.join(continuous_only)} "
                         f"{'applies' if len(continuous_only) == 1 else 'apply'} to the "
                         "continuous observer's design, not to the multi-rate one "
                         "--sample-period asks for")
    if args.sample_period is None and sampled_only:
        raise ValueError(f"observer-design: {', '.join(sampled_only)} "
                         f"{'applies' if len(sampled_only) == 1 else 'apply'} only with "
                         "--sample-period (the multi-rate observer's design)")
    for option, value in OBSERVER_DESIGN_ONLY_OPTIONS.items():
        if getattr(args, value) is None:
            setattr(args, value, OBSERVER_DESIGN_DEFAULTS[value])
    if args.T2 is None:
        from auv_drake.model.observer_lmi import PAPER_T2
        args.T2 = PAPER_T2
    if args.sample_period is not None:
        return _cmd_sampled_observer_design(args)
    if args.max_gain is None:
        args.max_gain = 20.0
    from auv_drake.model.observer_lmi import (
        ObserverDesignError,
        check_paper_gains,
        design_observer_gains,
        format_eigenvalues,
        paper_sigma_max,
    )

    paper = check_paper_gains(args.eps0, args.sigma)
    sigma_max = paper_sigma_max(args.eps0)
    try:
        design = design_observer_gains(args.T2, args.eps0, args.sigma, args.max_gain,
                                       args.decay_rate, required_margin=args.required_margin)
        design_error = None
    except ObserverDesignError as error:
        design, design_error = None, str(error)

    if args.json:
        output = {
            "paper_gains_feasible": paper.feasible,
            "paper_margin": paper.margin,
            "paper_riccati_margin": paper.riccati_margin,
            "paper_failures": paper.failures,
            "paper_A_o_eigenvalues": [[float(z.real), float(z.imag)]
                                      for z in paper.A_o_eigenvalues],
            "paper_sigma_max": sigma_max,
            "eps0": args.eps0,
            "sigma": args.sigma,
            "designed": design.as_dict() if design is not None else None,
        }
        if design_error is not None:
            output["design_error"] = design_error
        print(json.dumps(output, indent=2))
    else:
        print(f"Paper gains (Eq. 38-39) at eps0 = {args.eps0:g}, sigma = {args.sigma:g}: "
              f"{'feasible' if paper.feasible else 'INFEASIBLE (' + paper.failure + ')'}")
        print(f"  LMI (Eq. 25) largest eigenvalue {paper.margin:+.4f}, "
              f"Riccati (Eq. 21) {paper.riccati_margin:+.4f}")
        print(f"  A_o eigenvalues: {format_eigenvalues(paper.A_o_eigenvalues)}")
        print(f"  largest sigma with these gains at eps0 = {args.eps0:g}: {sigma_max:.4f}")
        if design is None:
            print(f"Design failed: {design_error}")
        else:
            print(f"Designed gains ({design.solver}; smallest |L| bound meeting margin "
                  f"{args.required_margin:g}"
                  + (f", decay rate {args.decay_rate:g}" if args.decay_rate else "") + "):")
            print(f"  T2 = {design.T2}")
            print(f"  L1 = {[round(v, 4) for v in design.L1]}")
            print(f"  L2 = {[round(v, 4) for v in design.L2]}")
            blocks = [round(design.P[0][0], 4), round(design.P[0][3], 4), round(design.P[3][3], 4)]
            print(f"  P blocks [[p1 I, p2 I], [p2 I, p3 I]]: p = {blocks}")
            low, high = design.gain_bound_bracket
            print(f"  gain bound {design.gain_bound:.4f} (bisection bracket [{low:.4f}, "
                  f"{high:.4f}]), LMI largest eigenvalue "
                  f"{design.margin:+.4f}")
            print(f"  A_o eigenvalues: {format_eigenvalues(design.check.A_o_eigenvalues)}")
    return 0 if design is not None else 1


def _cmd_sweep(args) -> int:
    from auv_drake.campaigns.execution import CampaignInterrupted, WorkersLost, run_campaign
    from auv_drake.campaigns.spec import expand_campaign, parse_grid, parse_seeds
    from auv_drake.campaigns.store import RESULTS_CSV

    out_dir = args.out or os.path.join("runs", "sweep")
    grid = parse_grid(args.set or [])
    seeds = parse_seeds(args.seeds) if args.seeds is not None else None
    try:
        with _new_folder_removed_if_refused(out_dir):
            _check_campaign_arguments(args, out_dir)
            specs = expand_campaign(args.scenarios, seeds=seeds, grid=grid,
                                    duration=args.duration, stream=sys.stderr)
            rows = run_campaign(specs, out_dir, workers=args.workers, scheduler=args.scheduler,
                                retry_failed=args.retry_failed,
                                worker_timeout_s=args.worker_timeout,
                                batch_size=args.batch_size)
    except CampaignInterrupted as error:
        print(f"auv-drake sweep: {error}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except WorkersLost as error:
        print(f"auv-drake sweep: {error}", file=sys.stderr)
        return EXIT_WORKERS_LOST
    counts = {}
    for row in rows:
        counts[row["status"]] = counts.get(row["status"], 0) + 1
    print(json.dumps({"runs": len(rows), "status": counts,
                      "results": os.path.join(out_dir, RESULTS_CSV)}, indent=2))
    return 0


@contextlib.contextmanager
def _new_folder_removed_if_refused(out_dir: str):
    """A campaign folder that this command creates is removed again when the command is refused
    (ValueError) while the folder is still empty: a refusal leaves nothing behind."""
    existed = os.path.lexists(out_dir)
    try:
        yield
    except ValueError:
        if not existed and os.path.isdir(out_dir) and not os.listdir(out_dir):
            os.rmdir(out_dir)
        raise


def _check_campaign_arguments(args, out_dir: str) -> None:
    """The checks of sweep's and compare's flags that need no scenario (ValueError, exit 2);
    ``args.batch_size`` becomes None (automatic) or an integer."""
    from auv_drake.model.validation import check_integer, check_number
    from auv_drake.campaigns.batching import parse_batch_size
    from auv_drake.campaigns.store import prepare_campaign_folder

    check_integer("--workers", args.workers, 0, 1024)
    args.batch_size = parse_batch_size(args.batch_size)
    check_number("--worker-timeout", args.worker_timeout, 0.0, strict=True)
    if args.scheduler is not None:
        from auv_drake.campaigns.execution import check_scheduler_address
        check_scheduler_address(args.scheduler)
    if args.duration is not None:
        check_number("--duration", args.duration, 0.0, strict=True)
    prepare_campaign_folder(out_dir)


def _cmd_compare(args) -> int:
    from auv_drake.campaigns.execution import CampaignInterrupted, WorkersLost
    from auv_drake.campaigns.report import compare, comparison_markdown
    from auv_drake.campaigns.spec import MAX_SEED, split_top_level
    from auv_drake.model.validation import check_integer
    from auv_drake.simulation.scenario import CONTROLLER_KINDS

    out_dir = args.out or os.path.join("runs", "compare")
    if args.seed is not None:
        check_integer("--seed", args.seed, 0, MAX_SEED)
    controllers = (split_top_level(args.controllers) if args.controllers is not None
                   else list(CONTROLLER_KINDS))
    try:
        with _new_folder_removed_if_refused(out_dir):
            _check_campaign_arguments(args, out_dir)
            rows, paths = compare(args.scenarios, controllers, out_dir, duration=args.duration,
                                  seed=args.seed, workers=args.workers,
                                  scheduler=args.scheduler,
                                  worker_timeout_s=args.worker_timeout,
                                  batch_size=args.batch_size)
    except CampaignInterrupted as error:
        print(f"auv-drake compare: {error}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except WorkersLost as error:
        print(f"auv-drake compare: {error}", file=sys.stderr)
        return EXIT_WORKERS_LOST
    print(comparison_markdown(rows))
    print("wrote: " + ", ".join(paths.values()), file=sys.stderr)
    return 0


def _add_campaign_execution_arguments(parser):
    parser.add_argument("--out", help="campaign folder (results are kept there; rerun to resume)")
    parser.add_argument("--duration", type=_FLOAT, help="override every scenario's duration, s")
    parser.add_argument("--workers", type=_INTEGER, default=2,
                        help="local worker processes (default 2; 0 runs in this process)")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="run on this Dask distributed scheduler (e.g. tcp://host:8786; "
                             "refused at once if not an address, after 5 s if unreachable)")
    parser.add_argument("--worker-timeout", type=_FLOAT, default=300.0, metavar="SECONDS",
                        help="with --scheduler: stop (exit 4) after this long with no Dask "
                             "worker and no run finishing (default 300)")
    parser.add_argument("--batch-size", metavar="N|auto", default=None,
                        help="runs simulated together in one diagram on a worker (default "
                             "auto: as large as keeps every worker busy, 8 to 200, smaller "
                             "groups run alone; 1: every run alone)")


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="auv-drake",
        description="Observer-based fault-tolerant control of the ODIN AUV (Liu et al. 2024) "
                    "as a Drake diagram.")
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="simulate a scenario and write its results")
    run.add_argument("scenario", help="built-in name (see `auv-drake scenarios`) or a YAML file")
    run.add_argument("--out", help="output folder (default runs/NAME)")
    run.add_argument("--seed", type=_SEED, help="override the scenario's seed (0..2^32-1)")
    run.add_argument("--duration", type=_DURATION, help="override the simulated time, s")
    run.add_argument("--blocks", choices=("symbolic", "python"),
                     help="override the scenario's block_implementation (python: the Python "
                          "LeafSystems themselves, e.g. to debug a block)")
    run.add_argument("--meshcat", action="store_true", help="serve a live meshcat view")
    run.add_argument("--meshcat-port", type=_PORT, default=None)
    run.add_argument("--rate", type=_number_option(0, maximum=MAX_RATE), default=1.0,
                     help="real-time rate with --meshcat (default 1.0)")
    run.add_argument("--no-playback", action="store_true", help="skip playback.html")
    run.add_argument("--quiet", action="store_true", help="no progress lines")
    run.set_defaults(func=_cmd_run)

    scen = sub.add_parser("scenarios", help="list the built-in scenarios")
    scen.set_defaults(func=_cmd_scenarios)

    plot = sub.add_parser("plot", help="redraw figures 2-5 from a run folder")
    plot.add_argument("run_dir")
    plot.add_argument("--out", help="folder for the figures (default: the run folder)")
    plot.set_defaults(func=_cmd_plot)

    playback = sub.add_parser(
        "playback", help="replay a saved run in meshcat or HTML",
        description="Replay a saved run (DIR/log.npz) without re-simulating: write a "
                    "self-contained playback HTML (default), or draw it live in Meshcat.")
    playback.add_argument("run_dir", help="run folder holding log.npz (or the log.npz itself)")
    playback.add_argument("--live", action="store_true",
                          help="replay in a live Meshcat server instead of writing HTML")
    playback.add_argument("--out", help="HTML file to write (default DIR/playback.html)")
    playback.add_argument("--rate", type=_number_option(0, maximum=MAX_RATE), default=1.0,
                          help="real-time rate of --live (default 1.0; 0 = as fast as possible)")
    playback.add_argument("--port", type=_PORT, default=None, help="Meshcat port for --live")
    playback.add_argument("--fps", type=_number_option(0, strict=True, maximum=MAX_FPS),
                          default=30.0,
                          help="animation frames per second of the HTML (default 30)")
    playback.add_argument("--no-wait", action="store_true",
                          help="with --live: exit when the replay ends instead of serving on")
    playback.set_defaults(func=_cmd_playback)

    open_loop = sub.add_parser("open-loop", help="open-loop run of plant, current, faults, "
                                                 "allocation under a constant force command")
    open_loop.add_argument("--out", default="runs/open-loop")
    open_loop.add_argument("--force", type=_number_option(-MAX_FORCE, maximum=MAX_FORCE), nargs=3,
                           default=[40.0, 0.0, 2.0],
                           metavar=("X", "Y", "N"), help="body-frame command [N, N, N m]")
    open_loop.add_argument("--duration", type=_DURATION, default=30.0, help="simulated time, s")
    open_loop.add_argument("--current", choices=("gauss_markov", "constant", "none"),
                           default="gauss_markov")
    open_loop.add_argument("--fault", action="store_true", help="apply the Eq. 41 ramp fault")
    open_loop.add_argument("--seed", type=_SEED, default=0)
    from auv_drake.simulation.scenario import INTEGRATION_SCHEMES
    open_loop.add_argument("--integrator", default="runge_kutta3", choices=INTEGRATION_SCHEMES)
    open_loop.add_argument("--accuracy", type=_number_option(0, strict=True, maximum=1),
                           default=1e-4, help="integrator accuracy, in (0, 1] (default 1e-4)")
    open_loop.add_argument("--parameters", help="VehicleConfig YAML file")
    open_loop.set_defaults(func=_cmd_open_loop)

    sweep = sub.add_parser(
        "sweep", help="campaign over scenarios x seeds x parameter grids (parallel, resumable)",
        description="Run every combination of scenario, --set grid point and seed; one row per "
                    "run in DIR/results.csv and results.parquet. Diverged runs are recorded, "
                    "not fatal; rerunning the same command skips finished runs.")
    sweep.add_argument("scenarios", nargs="+", help="built-in names or YAML files")
    sweep.add_argument("--seeds", help="seeds, e.g. 0-99 or 0,3,7 (default: each scenario's)")
    sweep.add_argument("--set", action="append", metavar="KEY=V1,V2",
                       help="grid over a dotted scenario key, e.g. controller.k=20,40 "
                            "(repeat for more keys; lists in brackets: controller.Lambda=[5,5,5])")
    sweep.add_argument("--retry-failed", action="store_true",
                       help="redo runs recorded as failed (diverged runs are kept)")
    _add_campaign_execution_arguments(sweep)
    sweep.set_defaults(func=_cmd_sweep)

    comparison = sub.add_parser(
        "compare", help="run controllers x scenarios; table (CSV, Markdown) and bar plot",
        description="Each scenario with each controller kind; writes comparison.csv, "
                    "comparison.md and comparison.png beside the campaign's results table.")
    comparison.add_argument("scenarios", nargs="+", help="built-in names or YAML files")
    comparison.add_argument("--controllers",
                            help="comma-separated controller kinds (default: all: adaptive_rnn, "
                                 "rnn_measured_velocity, pid, computed_torque, lqr)")
    comparison.add_argument("--seed", type=_INTEGER, help="override every scenario's seed")
    _add_campaign_execution_arguments(comparison)
    comparison.set_defaults(func=_cmd_compare)

    from auv_drake.blocks.plant_linearization import OPERATING_POINT_NAMES
    linearize = sub.add_parser(
        "linearize",
        help="linearise the plant at operating points (see `auv-drake linearize --help`)",
        description="Linearise the ODIN plant (thrust -> state) at "
                    "operating points and report A, B, eigenvalues and "
                    "controllability rank.")
    linearize.add_argument(
        "--json", action="store_true", help="print JSON instead of text")
    linearize.add_argument(
        "--point", action="append", choices=OPERATING_POINT_NAMES,
        metavar="NAME",
        help="operating point (repeatable; default: all of "
             f"{', '.join(OPERATING_POINT_NAMES)})")
    linearize.add_argument(
        "--parameters", metavar="FILE.yaml",
        help="VehicleConfig YAML file (default: paper-notes values)")
    linearize.set_defaults(func=_cmd_linearize)

    design = sub.add_parser(
        "observer-design",
        help="check the paper's observer gains and design new ones (LMI, cvxpy) "
             "(see `auv-drake observer-design --help`)",
        description="Check the paper's sliding-mode observer gains (Eq. 38-39) against the LMI of "
                    "Eq. 25 and design a new set with cvxpy.")
    positive = _number_option(0, strict=True, maximum=1e6)
    non_negative = _number_option(0, maximum=1e6)
    design.add_argument("--eps0", type=positive, default=None, help="Young's weight eps0 (default 1)")
    design.add_argument("--sigma", type=non_negative, default=None,
                        help="Lipschitz bound of F - F_hat, Eq. 13 (default 0.5)")
    design.add_argument("--max-gain", type=positive, default=None,
                        help="largest acceptable per-axis gain norm (default 20; with "
                             "--sample-period: no bound)")
    design.add_argument("--decay-rate", type=non_negative, default=None,
                        help="required decay rate alpha, 1/s (default none; with "
                             "--sample-period: 1)")
    design.add_argument("--required-margin", type=non_negative, default=None,
                        help="LMI largest eigenvalue must be <= -this (default 0.05)")
    design.add_argument("--T2", type=positive, default=None, help="T2 (default 1.2, Eq. 38)")
    design.add_argument("--json", action="store_true", help="print JSON instead of text")
    sampled = design.add_argument_group(
        "multi-rate observer (a sensor channel's sampled design, discrete LMI)")
    sampled.add_argument("--sample-period", type=_number_option(1e-4, maximum=1e3), default=None,
                         metavar="H",
                         help="the channel's sample period, s: design the multi-rate observer's "
                              "gain K = [k_p, k_v] instead of the continuous observer's")
    sampled.add_argument("--latency", type=_number_option(0, maximum=1e3), default=None,
                         help="the channel's latency, s (default 0)")
    sampled.add_argument("--noise", type=non_negative, default=None,
                         help="the channel's noise standard deviation, m or rad (default 0)")
    sampled.add_argument("--position-weight", type=non_negative, default=None,
                         help="weight of the position error beside the velocity error in the "
                              "noise gain, 1/s (default 0)")
    design.set_defaults(func=_cmd_observer_design)

    return parser


def main(argv=None) -> int:
    from auv_drake.campaigns import stopping

    argv = list(sys.argv[1:] if argv is None else argv)
    with stopping.broken_pipes_guarded(), stopping.handled():
        try:
            args = make_parser().parse_args(argv)
            status = args.func(args)
        except ValueError as error:
            print(f"auv-drake: error: {error}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except KeyboardInterrupt:
            # Where no command stops cleanly by itself (before any work, between its steps).
            print(f"auv-drake: {stopping.stopped_by()}", file=sys.stderr)
            return stopping.exit_status()
        except Exception as error:
            if stopping.received() is None:
                raise
            # The signal's KeyboardInterrupt landed in a library being set up (pydrake's
            # initialisation turns it into an error of its own): still a stop, not a failure.
            reason = str(error).splitlines()[0] if str(error) else ""
            print(f"auv-drake: {stopping.stopped_by()} ({type(error).__name__}: {reason}, "
                  "raised where the signal landed)", file=sys.stderr)
            return stopping.exit_status()
        return stopping.exit_status() if status == EXIT_INTERRUPTED else status


if __name__ == "__main__":
    sys.exit(main())
