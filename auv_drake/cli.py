"""The ``auv-drake`` command.

Sub-commands::

    auv-drake run SCENARIO|FILE.yaml --out DIR   simulate, write figures, metrics, log, playback
    auv-drake scenarios                          list the built-in scenarios
    auv-drake vehicles                           list the shipped vehicles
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

from auv_drake.commands import observer_design
from auv_drake.commands.options import (
    DURATION,
    FLOAT,
    INTEGER,
    MAX_FORCE,
    MAX_FPS,
    MAX_RATE,
    PORT,
    SEED,
    add_vehicle_argument,
    check_output_file,
    check_output_folder,
    number_option,
    vehicle_option,
)

EXIT_BAD_INPUT = 2

EXIT_DIVERGED = 3
#: A campaign stopped because its Dask scheduler or all its workers were lost (finished runs are
#: recorded; rerun to resume).
EXIT_WORKERS_LOST = 4
#: Stopped by Ctrl-C: a campaign (its finished runs are recorded; rerun to resume) or a run (the
#: results up to then are written, status "interrupted"). SIGTERM does the same and exits 143
#: (128 + the signal's number: ``auv_drake.campaigns.stopping.exit_status``).
EXIT_INTERRUPTED = 130



#: Seconds a run's build may take before ``auv-drake run`` says why: the first run after an
#: install compiles the filter's and the pose sensors' kernels (cached for later runs).
BUILD_NOTICE_AFTER_S = 3.0


@contextlib.contextmanager
def build_notice(after_s: float | None = None):
    """A line on stderr if the block inside takes longer than ``after_s`` s
    (``BUILD_NOTICE_AFTER_S``), printed while it runs."""
    import threading
    notice = threading.Timer(BUILD_NOTICE_AFTER_S if after_s is None else after_s, print, args=(
        "auv-drake: still building (a first run after an install compiles the filter's and "
        "the pose sensors' kernels, once; later runs load them)",), kwargs={"file": sys.stderr})
    notice.daemon = True
    notice.start()
    try:
        yield
    finally:
        notice.cancel()

def _cmd_run(args) -> int:
    from auv_drake.campaigns import stopping
    from auv_drake.model.validation import excerpt
    from auv_drake.simulation.health import format_health
    from auv_drake.reporting.run_folder import check_run_folder, write_run
    from auv_drake.simulation.plan import plan
    from auv_drake.simulation.run import RunInterrupted, build_run, simulate_run
    from auv_drake.simulation.scenario import load_scenario, replaced_blocks_refusal

    notes = []
    scenario = load_scenario(args.scenario, notes=notes, vehicle=args.vehicle,
                             validate=False)  # the plan validates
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
    try:
        run_plan = plan(scenario)  # validated once, after the options' edits
    except ValueError as error:
        raise ValueError(f"{args.scenario}: {error}") from None
    scenario = run_plan.scenario
    from auv_drake.simulation.feasibility import feasibility_warnings
    for warning in feasibility_warnings(scenario):
        print(f"auv-drake: warning: {warning}", file=sys.stderr)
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
        with build_notice():
            built = build_run(run_plan, progress_every=None if args.quiet else 5.0,
                              visualization=visualization,
                              real_time_rate=args.rate if args.meshcat else 0.0)
        result = simulate_run(built)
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
    if result.status == "interrupted":  # judged on the samples it has, and says so
        health_line = health_line.replace(
            "health:", f"health of the {metrics.get('simulated_time_s', 0.0):.3g} s simulated:", 1)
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


def _cmd_vehicles(args) -> int:
    from auv_drake.model.vehicle_files import vehicle_listing
    sys.stdout.write(vehicle_listing())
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
    check_output_folder("--out" if args.out else "the run folder", out)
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
        check_output_file("--out" if args.out else "the playback file",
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

    vehicle = vehicle_option(args.parameters, args.vehicle)
    check_output_folder("--out", args.out)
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
                   "parameters": args.parameters, "vehicle": vehicle.name},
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

    vehicle = vehicle_option(args.parameters, args.vehicle)
    names = tuple(args.point) if args.point else OPERATING_POINT_NAMES
    results = linearize_all(vehicle, names)
    if args.json:
        sys.stdout.write(results_to_json(results) + "\n")
    else:
        sys.stdout.write(format_report(results))
    return 0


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
                                    duration=args.duration, stream=sys.stderr,
                                    vehicle=args.vehicle, warning_stream=sys.stderr)
            rows = run_campaign(specs, out_dir, workers=args.workers, scheduler=args.scheduler,
                                retry_failed=args.retry_failed,
                                worker_timeout_s=args.worker_timeout,
                                batch_size=args.batch_size)
    except (CampaignInterrupted, WorkersLost) as error:
        return _campaign_stopped("sweep", error)
    counts = {}
    for row in rows:
        counts[row["status"]] = counts.get(row["status"], 0) + 1
    print(json.dumps({"runs": len(rows), "status": counts,
                      "results": os.path.join(out_dir, RESULTS_CSV)}, indent=2))
    return 0


def _campaign_stopped(command: str, error) -> int:
    """Say why campaign ``command`` stopped (its finished runs are recorded); its exit status."""
    from auv_drake.campaigns.execution import CampaignInterrupted
    print(f"auv-drake {command}: {error}", file=sys.stderr)
    return EXIT_INTERRUPTED if isinstance(error, CampaignInterrupted) else EXIT_WORKERS_LOST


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
    from auv_drake.campaigns.store import prepare_campaign_folder, refuse_foreign_folder

    check_integer("--workers", args.workers, 0, 1024)
    args.batch_size = parse_batch_size(args.batch_size)
    check_number("--worker-timeout", args.worker_timeout, 0.0, strict=True)
    if args.scheduler is not None:
        from auv_drake.campaigns.execution import check_scheduler_address
        check_scheduler_address(args.scheduler)
        if args.scheduler.startswith("inproc://"):
            raise ValueError(f"--scheduler {args.scheduler}: an inproc:// address names a "
                             "scheduler inside one Python process, and this command starts "
                             "none; give the scheduler's tcp:// address (or call run_campaign "
                             "from the process that holds it)")
    if args.duration is not None:
        check_number("--duration", args.duration, 0.0, strict=True)
    prepare_campaign_folder(out_dir)
    refuse_foreign_folder(out_dir)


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
                                  batch_size=args.batch_size, vehicle=args.vehicle)
    except (CampaignInterrupted, WorkersLost) as error:
        return _campaign_stopped("compare", error)
    print(comparison_markdown(rows))
    print("wrote: " + ", ".join(paths.values()), file=sys.stderr)
    return 0


def _add_campaign_execution_arguments(parser):
    parser.add_argument("--out", help="campaign folder (results are kept there; rerun to resume)")
    parser.add_argument("--duration", type=FLOAT, help="override every scenario's duration, s")
    parser.add_argument("--workers", type=INTEGER, default=2,
                        help="local worker processes (default 2; 0 runs in this process)")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="run on this Dask distributed scheduler (e.g. tcp://host:8786; "
                             "refused at once if not an address, after 5 s if unreachable)")
    parser.add_argument("--worker-timeout", type=FLOAT, default=300.0, metavar="SECONDS",
                        help="with --scheduler: stop (exit 4) after this long with no Dask "
                             "worker and no run finishing (default 300)")
    parser.add_argument("--batch-size", metavar="N|auto", default=None,
                        help="runs simulated together in one diagram on a worker (default "
                             "auto: as large as keeps every worker busy, 8 to 200, smaller "
                             "groups run alone; 1: every run alone)")
    add_vehicle_argument(parser, scenario=True)


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="auv-drake",
        description="Observer-based fault-tolerant control of the ODIN AUV (Liu et al. 2024) "
                    "as a Drake diagram.")
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="simulate a scenario and write its results")
    run.add_argument("scenario", help="built-in name (see `auv-drake scenarios`) or a YAML file")
    run.add_argument("--out", help="output folder (default runs/NAME)")
    run.add_argument("--seed", type=SEED, help="override the scenario's seed (0..2^32-1)")
    run.add_argument("--duration", type=DURATION, help="override the simulated time, s")
    run.add_argument("--blocks", choices=("symbolic", "python"),
                     help="override the scenario's block_implementation (python: the Python "
                          "LeafSystems themselves, e.g. to debug a block)")
    run.add_argument("--meshcat", action="store_true", help="serve a live meshcat view")
    run.add_argument("--meshcat-port", type=PORT, default=None)
    run.add_argument("--rate", type=number_option(0, maximum=MAX_RATE), default=1.0,
                     help="real-time rate with --meshcat (default 1.0)")
    run.add_argument("--no-playback", action="store_true", help="skip playback.html")
    run.add_argument("--quiet", action="store_true", help="no progress lines")
    add_vehicle_argument(run, scenario=True)
    run.set_defaults(func=_cmd_run)

    scen = sub.add_parser("scenarios", help="list the built-in scenarios")
    scen.set_defaults(func=_cmd_scenarios)

    vehicles = sub.add_parser("vehicles", help="list the shipped vehicles (docs/vehicles.md)")
    vehicles.set_defaults(func=_cmd_vehicles)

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
    playback.add_argument("--rate", type=number_option(0, maximum=MAX_RATE), default=1.0,
                          help="real-time rate of --live (default 1.0; 0 = as fast as possible)")
    playback.add_argument("--port", type=PORT, default=None, help="Meshcat port for --live")
    playback.add_argument("--fps", type=number_option(0, strict=True, maximum=MAX_FPS),
                          default=30.0,
                          help="animation frames per second of the HTML (default 30)")
    playback.add_argument("--no-wait", action="store_true",
                          help="with --live: exit when the replay ends instead of serving on")
    playback.set_defaults(func=_cmd_playback)

    open_loop = sub.add_parser("open-loop", help="open-loop run of plant, current, faults, "
                                                 "allocation under a constant force command")
    open_loop.add_argument("--out", default="runs/open-loop")
    open_loop.add_argument("--force", type=number_option(-MAX_FORCE, maximum=MAX_FORCE), nargs=3,
                           default=[40.0, 0.0, 2.0],
                           metavar=("X", "Y", "N"), help="body-frame command [N, N, N m]")
    open_loop.add_argument("--duration", type=DURATION, default=30.0, help="simulated time, s")
    open_loop.add_argument("--current", choices=("gauss_markov", "constant", "none"),
                           default="gauss_markov")
    open_loop.add_argument("--fault", action="store_true", help="apply the Eq. 41 ramp fault")
    open_loop.add_argument("--seed", type=SEED, default=0)
    from auv_drake.simulation.scenario import INTEGRATION_SCHEMES
    open_loop.add_argument("--integrator", default="runge_kutta3", choices=INTEGRATION_SCHEMES)
    open_loop.add_argument("--accuracy", type=number_option(0, strict=True, maximum=1),
                           default=1e-4, help="integrator accuracy, in (0, 1] (default 1e-4)")
    open_loop.add_argument("--parameters", help="VehicleConfig YAML file")
    add_vehicle_argument(open_loop)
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
    comparison.add_argument("--seed", type=INTEGER, help="override every scenario's seed")
    _add_campaign_execution_arguments(comparison)
    comparison.set_defaults(func=_cmd_compare)

    from auv_drake.blocks.plant_linearization import OPERATING_POINT_NAMES
    linearize = sub.add_parser(
        "linearize",
        help="linearise the plant at operating points (see `auv-drake linearize --help`)",
        description="Linearise the vehicle's plant (thrust -> state; ODIN unless --vehicle "
                    "or --parameters gives another) at "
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
        help="VehicleConfig YAML file (default: the values of docs/paper.md §1)")
    add_vehicle_argument(linearize)
    linearize.set_defaults(func=_cmd_linearize)

    observer_design.add_parser(sub)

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
