"""Benchmark of the closed loop: speed, accuracy and memory of a scenario (default: the paper's).

Prints, for the scenario (60 s for the paper's):

1. one run: build time, simulation wall time (imports and diagram build excluded), real-time
   factor, integrator steps and derivative evaluations, tracking metrics against the acceptance
   bar (best of ``--repeat`` runs, so that a busy machine disturbs it less);
2. where the time goes: a cProfile of one run with every function's own time charged to the block
   of the diagram it belongs to (numpy and pydrake calls are charged to the block that made them;
   "Drake C++" is the simulator, integrator, event dispatch, loggers and C++ primitives);
3. peak resident memory (``ru_maxrss``) of one run in a fresh process;
4. the same run across integrators (runge_kutta3, runge_kutta5, radau3, implicit_euler) and
   accuracies (1e-3, 1e-4, 1e-5), and fixed-step explicit_euler, runge_kutta2, runge_kutta3 at
   the scenario's max_step_size, each with its tracking errors, so that speed is never bought
   with accuracy (each in a fresh process, with a wall-time limit);
5. campaign throughput: runs per minute over several seeds with a pool of worker processes;
6. the floor of this stack: the run with a controller that reads its inputs and holds zero force
   (:class:`NullController`: the same events, every other block as in the run),
   error-controlled and fixed-step, beside the 0.6 s that a real-time factor of 100 needs;
7. batches (``--only batch``): one diagram carrying N vehicles (``auv_drake.simulation.batch``)
   at N = ``--batch-sizes`` (1, 10, 100, 1000), seeds 0..N-1, each in a fresh process on one
   core: runs per minute, vehicle-seconds per wall-second and peak memory, ms per step beside
   Drake's integrator floor on the same state (``integrator_floor``: C++ integrators with zero
   derivatives, as wide as the batch's continuous-state blocks) and the vehicle-seconds per
   wall-second that floor allows if every block cost nothing; then the best N on
   ``--workers`` processes at once, and the campaign's single-run path (batch size 1) on as
   many workers, so that the ratio is measured on one machine in one run; last, the
   ``--campaign-seeds``-seed paper campaign through ``auv-drake sweep`` itself on ``--workers``
   workers at batch size 1 and at the automatic batch size
   (:mod:`auv_drake.studies.campaign_benchmark`): its figures are the JSON's
   ``single_runs_per_minute``, ``best_runs_per_minute`` and ``best_batch_size`` (the
   direct-process figures above are kept as ``direct_*``);
8. the realistic presets (``--only presets``): ``tank_mocap``, ``acoustic_10hz`` and
   ``paper_estimated`` (sensors, the EKF, the effectiveness estimator, the fault-aware
   allocation), each one run's real-time factor beside the paper run's (best of ``--repeat``,
   the same process) and its ``--campaign-seeds``-seed campaign through ``auv-drake sweep`` on
   ``--workers`` workers at batch size 1 and at the automatic size; each one's first run after
   an install and its next (:mod:`auv_drake.studies.start_time`); the JSON's ``presets`` key.

Sections 3 to 6 run the scenario's ``block_implementation`` ("symbolic" for the built-in
scenarios: the continuous-time blocks traced into Drake's C++ SymbolicVectorSystem); section 1
runs both "symbolic" and "python" (``--blocks`` chooses). Section 2 always profiles the "python"
blocks, whose time it can charge block by block (a traced block is C++ and shows up as
"Drake C++").

``diagrams/benchmark.py`` is the command line; :func:`run_benchmark` prints the sections and
returns the report.
"""

import copy
import cProfile
import dataclasses
import importlib
import json
import multiprocessing
import os
import pstats
import resource
import sys
import time

import numpy as np

from auv_drake.blocks.baselines import SampledTrackingController
from auv_drake.simulation.metrics import (
    PAPER_MEAN_ABS_ERROR,
    VELOCITY_RELATIVE_RMS_BAR,
    meets_acceptance_bar,
)
from auv_drake.studies.start_time import START_KEYS, each_start_times

SWEEP_SCHEMES = ("runge_kutta3", "runge_kutta5", "radau3", "implicit_euler")
SWEEP_ACCURACIES = (1e-3, 1e-4, 1e-5)
#: Fixed-step candidates (no error control; step = the scenario's max_step_size, which for the
#: paper equals the controller period, so every step ends on a controller sample anyway).
FIXED_STEP_SCHEMES = ("explicit_euler", "runge_kutta2", "runge_kutta3")
#: (scheme, accuracy, error control) of --quick.
QUICK_SWEEP = (("runge_kutta3", 1e-3, True), ("runge_kutta3", 1e-4, True),
               ("runge_kutta5", 1e-4, True), ("explicit_euler", None, False))
SECTIONS = ("run", "profile", "memory", "sweep", "campaign", "floor", "batch", "presets")
#: Sections run only when asked for (``--only``): each takes many minutes.
LONG_SECTIONS = ("batch", "presets")
#: The realistic presets of the presets section, and the run their speed is set beside.
REALISTIC_PRESETS = ("tank_mocap", "acoustic_10hz", "paper_estimated")
REFERENCE_PRESET = "paper"
#: Where the presets' files are: the repository's diagrams/scenarios.
PRESET_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(
    os.path.abspath(__file__)))), "diagrams", "scenarios")
#: Batch sizes of the batch section.
BATCH_SIZES = (1, 10, 100, 1000)
#: Wall time of the 60 s paper run at a real-time factor of 100 (the project's speed target).
TARGET_WALL_TIME_S = 0.6


def select_sections(only=None, quick=False) -> set:
    """The sections to run: ``only`` (comma-separated), else all but the long ones (batch,
    presets; and campaign if ``quick``). Raises ValueError naming an unknown section."""
    if not only:
        return set(SECTIONS) - set(LONG_SECTIONS) - ({"campaign"} if quick else set())
    sections = {s.strip() for s in only.split(",") if s.strip()}
    unknown = sections - set(SECTIONS)
    if unknown:
        raise ValueError(f"unknown sections {sorted(unknown)}; choose from {SECTIONS}")
    return sections


def parse_batch_sizes(text: str) -> list:
    """``--batch-sizes``: comma-separated integers >= 1 (ValueError otherwise)."""
    try:
        sizes = [int(size) for size in text.split(",") if size.strip()]
    except ValueError:
        raise ValueError(f"--batch-sizes must be integers, got {text!r}") from None
    if not sizes or min(sizes) < 1:
        raise ValueError(f"--batch-sizes must be integers >= 1, got {text!r}")
    return sizes


# -- one run ----------------------------------------------------------------------------------

def make_scenario(name, duration=None, seed=None, scheme=None, accuracy=None,
                  error_control=None, blocks=None):
    """The scenario ``name`` with the given settings changed (None: the scenario's), validated."""
    from auv_drake.simulation.scenario import load_scenario

    scenario = load_scenario(name)
    scenario.simulator = copy.copy(scenario.simulator)
    for target, field, value in (
            (scenario, "block_implementation", blocks),
            (scenario, "duration", None if duration is None else float(duration)),
            (scenario, "seed", None if seed is None else int(seed)),
            (scenario.simulator, "integration_scheme", scheme),
            (scenario.simulator, "accuracy", None if accuracy is None else float(accuracy)),
            (scenario.simulator, "use_error_control",
             None if error_control is None else bool(error_control))):
        if value is not None:
            setattr(target, field, value)
    scenario.validate()
    return scenario


def timed_run(scenario, block_replacements=None) -> dict:
    """Run ``scenario`` once with ``run_scenario``; the figures of one run as a flat dict."""
    from auv_drake.simulation.run import run_scenario

    cpu_start = time.process_time()
    result = run_scenario(scenario, block_replacements=block_replacements)
    cpu_time = time.process_time() - cpu_start
    metrics = result.metrics
    integrator = metrics["integrator"]
    return {
        "scenario": scenario.name,
        "seed": int(scenario.seed),
        "scheme": integrator["scheme"],
        "accuracy": integrator["accuracy"],
        "error_control": bool(scenario.simulator.use_error_control),
        "block_implementation": scenario.block_implementation,
        "max_step_size": float(scenario.simulator.max_step_size),
        "status": result.status,
        "message": result.message,
        "simulated_time_s": metrics["simulated_time_s"],
        "build_time_s": metrics["build_time_s"],
        "sim_wall_time_s": metrics["sim_wall_time_s"],
        "cpu_time_s": cpu_time,  # build + simulation + metrics, this process only
        "real_time_factor": metrics["real_time_factor"],
        "steps": integrator["steps_taken"],
        "derivative_evaluations": integrator["derivative_evaluations"],
        "mean_abs_error": metrics.get("mean_abs_error"),
        "velocity_rms_error_relative_after_3s": metrics.get(
            "velocity_rms_error_relative_after_3s"),
        "meets_bar": meets_acceptance_bar(metrics),
        "max_rss_mb": max_rss_mb(),
    }


def max_rss_mb() -> float:
    """Peak resident set size of this process so far, MB (Linux reports kB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_job(job):
    """Worker entry point: ``make_scenario`` arguments -> ``timed_run`` figures."""
    return timed_run(make_scenario(*job))


def best_of(repeat, scenario, block_replacements=None) -> dict:
    """The fastest of ``repeat`` timed runs, with every run's wall time."""
    runs = [timed_run(scenario, block_replacements) for _ in range(repeat)]
    best = min(runs, key=lambda figures: figures["sim_wall_time_s"])
    best["wall_times_s"] = [figures["sim_wall_time_s"] for figures in runs]
    return best


class NullController(SampledTrackingController):
    """The controller slot computing nothing: each period it reads its inputs (so every block
    upstream is evaluated as for the real controller) and holds zero outputs."""

    def __init__(self, default_controller):
        super().__init__(default_controller.vehicle, default_controller.params.period,
                         np.zeros(3))

    def control_law(self, context, eta, eta_dot, reference, error, error_rate, integral):
        return np.zeros(3), np.zeros(3)


def integrator_floor(scenario, batch_size: int, duration: float = 5.0) -> dict:
    """Drake's own cost per step on a batch's continuous-state layout: one C++ ``Integrator``
    (x_dot = u, u = 0) per continuous-state block of the batch diagram, each as wide as that
    block's N-vehicle state, under the scenario's simulator settings for ``duration`` s. No
    Python runs and the derivatives are zero, so this is the integrator's work on the
    diagram's state (a Supervector, read entry by entry) and the simulator's loop: the least a
    step of the real batch can cost. Returns its ms per step and steps."""
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, Integrator

    from auv_drake.simulation.batch import build_batch
    from auv_drake.simulation.run import MAX_STEP_SLACK

    one = build_batch([scenario]).diagram
    one_context = one.CreateDefaultContext()
    sizes = [system.GetMyContextFromRoot(one_context).num_continuous_states()
             for system in one.GetSystems()]
    builder = DiagramBuilder()
    for size in (size for size in sizes if size):
        integrator = builder.AddSystem(Integrator(size * batch_size))
        source = builder.AddSystem(ConstantVectorSource(np.zeros(size * batch_size)))
        builder.Connect(source.get_output_port(), integrator.get_input_port())
    simulator = Simulator(builder.Build())
    config = copy.copy(scenario.simulator)
    config.target_realtime_rate = 0.0
    ApplySimulatorConfig(config, simulator)
    if config.use_error_control:  # as simulate_batch
        simulator.get_mutable_integrator().set_maximum_step_size(
            config.max_step_size * (1.0 + MAX_STEP_SLACK))
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(duration)
    wall = time.perf_counter() - start
    steps = simulator.get_integrator().get_num_steps_taken()
    return {"integrator_floor_ms_per_step": 1e3 * wall / max(steps, 1),
            "integrator_floor_steps": steps,
            "continuous_states_per_vehicle": int(sum(sizes))}


def batch_job(job) -> dict:
    """Worker entry point of the batch section: (scenario, duration, batch size, first seed) ->
    the figures of one ``simulate_batch`` of that many seeds (build included in the wall time)."""
    from auv_drake.simulation.batch import simulate_batch

    name, duration, batch_size, first_seed = job
    base = make_scenario(name, duration)
    scenarios = [dataclasses.replace(base, seed=first_seed + i) for i in range(batch_size)]
    cpu_start = time.process_time()
    start = time.perf_counter()
    results = simulate_batch(scenarios)
    wall = time.perf_counter() - start
    cpu = time.process_time() - cpu_start
    simulated = sum(result.metrics["simulated_time_s"] for result in results)
    steps = results[0].metrics["integrator"]["steps_taken"]
    build = results[0].metrics["build_time_s"] * batch_size  # the batch's, in ``wall``
    floor = integrator_floor(base, batch_size)
    return {
        "batch_size": batch_size, "first_seed": first_seed, "wall_time_s": wall,
        "cpu_time_s": cpu, "build_time_s": build,
        "runs_per_minute": 60.0 * batch_size / wall,
        "vehicle_seconds_per_wall_second": simulated / wall,
        "vehicle_seconds_per_cpu_second": simulated / cpu,
        "steps": steps,
        # The simulation alone (the build is in wall_time_s), as the floor is timed.
        "ms_per_step": 1e3 * (wall - build) / max(steps, 1),
        **floor,
        # Vehicle-seconds per wall-second if every block cost nothing: the integrator floor.
        "vehicle_seconds_per_wall_second_ceiling": simulated / max(
            1e-3 * floor["integrator_floor_ms_per_step"] * steps, 1e-12),
        "diverged": sum(result.diverged for result in results),
        "mean_abs_error_seed0": results[0].metrics.get("mean_abs_error"),
        "max_rss_mb": max_rss_mb(),
    }


def in_fresh_process(function, job, timeout):
    """``function(job)`` in a new process (its own peak memory, clean figures); None after
    ``timeout`` s."""
    pool = multiprocessing.get_context("spawn").Pool(1)
    try:
        return pool.apply_async(function, (job,)).get(timeout)
    except multiprocessing.TimeoutError:
        return None
    finally:
        pool.terminate()
        pool.join()


def parallel(function, jobs, workers):
    """``function`` over ``jobs`` on ``workers`` spawned processes; (results, elapsed s)."""
    start = time.perf_counter()
    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        results = pool.map(function, jobs)
    return results, time.perf_counter() - start


def batch_section(name, duration, batch_sizes, workers, single_runs, timeout, out) -> dict:
    """The figures of section 7 (see the module docstring)."""
    print("\n7. batches: one diagram carrying N vehicles (seeds 0..N-1), each N in a fresh "
          "process on one core", file=out)
    print(f"  {'N':>5s} {'wall s':>8s} {'cpu s':>8s} {'build s':>8s} {'runs/min':>9s} "
          f"{'veh-s/wall-s':>13s} {'veh-s/cpu-s':>12s} {'steps':>6s} {'peak MB':>8s} "
          f"{'ms/step':>8s} {'floor ms/step':>14s} {'ceiling veh-s/s':>16s}", file=out)
    rows = []
    for batch_size in batch_sizes:
        row = in_fresh_process(batch_job, (name, duration, batch_size, 0), timeout)
        if row is None:
            row = {"batch_size": batch_size, "status": "timeout", "timeout_s": timeout}
            print(f"  {batch_size:5d} timed out after {timeout:.0f} s", file=out)
        else:
            print(f"  {batch_size:5d} {row['wall_time_s']:8.2f} {row['cpu_time_s']:8.2f} "
                  f"{row['build_time_s']:8.2f} {row['runs_per_minute']:9.1f} "
                  f"{row['vehicle_seconds_per_wall_second']:13.1f} "
                  f"{row['vehicle_seconds_per_cpu_second']:12.1f} {row['steps']:6d} "
                  f"{row['max_rss_mb']:8.0f} {row['ms_per_step']:8.2f} "
                  f"{row['integrator_floor_ms_per_step']:14.3f} "
                  f"{row['vehicle_seconds_per_wall_second_ceiling']:16.1f}", file=out)
        rows.append(row)
        out.flush()
    timed = [row for row in rows if "runs_per_minute" in row]
    report = {"duration_s": duration, "one_core": rows, "workers": workers}
    if not timed:
        return report
    best = max(timed, key=lambda row: row["runs_per_minute"])
    report["best_batch_size"] = best["batch_size"]
    report["best_one_core_runs_per_minute"] = best["runs_per_minute"]
    report["best_one_core_vehicle_seconds_per_wall_second"] = best[
        "vehicle_seconds_per_wall_second"]
    jobs = [(name, duration, best["batch_size"], worker * best["batch_size"])
            for worker in range(workers)]
    results, elapsed = parallel(batch_job, jobs, workers)
    report["best_runs_per_minute"] = 60.0 * best["batch_size"] * workers / elapsed
    report["best_workers_results"] = results
    print(f"  best N = {best['batch_size']} on {workers} workers: {workers} batches in "
          f"{elapsed:.1f} s (start-up and imports included): "
          f"{report['best_runs_per_minute']:.1f} runs per minute", file=out)
    _, elapsed = parallel(run_job, [(name, duration, seed) for seed in range(single_runs)],
                          workers)
    report["single_runs_per_minute"] = 60.0 * single_runs / elapsed
    report["single_runs"] = single_runs
    print(f"  single-run path (batch size 1, the campaign's): {single_runs} runs on {workers} "
          f"workers in {elapsed:.1f} s: {report['single_runs_per_minute']:.1f} runs per minute; "
          f"ratio {report['best_runs_per_minute'] / report['single_runs_per_minute']:.1f}",
          file=out)
    return report


def presets_section(duration, repeat, campaign_seeds, workers, out,
                    presets=REALISTIC_PRESETS) -> dict:
    """The figures of section 8 (module docstring): per preset (a file of ``PRESET_DIR``) its
    single run (best of ``repeat``), cold and warm start and, with ``campaign_seeds`` > 0, its
    campaign's runs per minute at batch size 1 and at the automatic size, beside the paper's."""
    from auv_drake.studies.campaign_benchmark import measure_campaign_throughput

    print(f"\n8. the realistic presets beside {REFERENCE_PRESET!r}: one run each (best of "
          f"{repeat}), then each campaign through auv-drake sweep", file=out)
    print(f"  {'preset':18s} {'wall s':>8s} {'RTF':>7s} {'x paper':>8s} {'steps':>7s} "
          f"{'evals':>7s} {'mean_abs_error [x, y, psi]':>28s}", file=out)
    paths = {name: os.path.join(PRESET_DIR, f"{name}.yaml") for name in presets}
    paths[REFERENCE_PRESET] = REFERENCE_PRESET  # built in
    runs = {}
    for name in (REFERENCE_PRESET,) + tuple(presets):
        runs[name] = best_of(repeat, make_scenario(paths[name], duration))
    paper_rtf = runs[REFERENCE_PRESET]["real_time_factor"]
    for name, figures in runs.items():
        figures["ratio_to_paper_real_time_factor"] = figures["real_time_factor"] / paper_rtf
        print(f"  {name:18s} {figures['sim_wall_time_s']:8.3f} "
              f"{figures['real_time_factor']:7.1f} "
              f"{figures['ratio_to_paper_real_time_factor']:8.2f} {figures['steps']:7d} "
              f"{figures['derivative_evaluations']:7d} "
              f"{_fmt_list(figures['mean_abs_error']):>28s}", file=out)
    out.flush()
    report = {"duration_s": runs[REFERENCE_PRESET]["simulated_time_s"], "repeat": repeat,
              "paper_real_time_factor": paper_rtf, "presets": {}}
    for name, figures in each_start_times(paths, duration, out).items():
        runs[name].update(figures)
    report.update({key: runs[REFERENCE_PRESET][key] for key in START_KEYS})
    for name in presets:
        entry = report["presets"][name] = {
            key: runs[name][key] for key in (
                "real_time_factor", "ratio_to_paper_real_time_factor", "sim_wall_time_s",
                "wall_times_s", "build_time_s", "steps", "derivative_evaluations", "status",
                "mean_abs_error") + START_KEYS}
        if campaign_seeds > 0:
            entry.update(measure_campaign_throughput(
                seeds=campaign_seeds, workers=workers, duration=duration, stream=out,
                scenario=paths[name]))
        entry["campaign_scenario"] = name
    return report


# -- the profile, by block ----------------------------------------------------------------------

DRAKE = "Drake C++ (integrator, events, loggers, C++ blocks)"
#: Blocks of package functions called only from C++ (callback closures), by module.
MODULE_BLOCKS = {"paths.py": "path", "network.py": "controller"}
#: Package functions that are stages of a run rather than blocks; ``simulate_run``'s own time
#: is whatever ran in its frame outside any profiled call (the garbage collector, mostly).
STAGE_FUNCTIONS = {"build_run": "diagram build", "build_closed_loop": "diagram build",
                   "collect_log": "log and metrics", "tracking_metrics": "log and metrics",
                   "simulate_run": "simulate_run (unattributed)"}
SLOTS = ("plant", "current", "faults", "allocation", "path", "reference", "hedge", "observer",
         "controller")


def _block_methods(built) -> dict:
    """{(file, first line): block} of the package methods of the classes of ``built``'s blocks
    (and of its monitor), so that profile entries can be told apart by block."""
    blocks = [(name, getattr(built.loop, name)) for name in SLOTS] + [("monitor", built.monitor)]
    methods = {}
    for name, block in blocks:
        for klass in type(block).__mro__:
            if klass.__module__.startswith("auv_drake"):  # not pydrake's own classes
                for member in vars(klass).values():
                    code = getattr(getattr(member, "__func__", member), "__code__", None)
                    if code is not None:
                        methods[(os.path.realpath(code.co_filename), code.co_firstlineno)] = name
    return methods


def _is_drake_loop(function) -> bool:
    return function[0] == "~" and ("AdvanceTo" in function[2] or "Initialize" in function[2])


def group_profile_by_block(stats: pstats.Stats, built) -> dict:
    """{block: seconds}: each function's own time charged to a block of ``built`` (a
    ``simulation.BuiltRun``).

    A method of a block's class belongs to that block. A package function called from Python
    (a vehicle-math helper, the network math) and any library function (numpy, pydrake bindings
    such as ``Eval``) is charged to its callers in proportion to the time spent under each
    caller. A package function called only from C++ (a callback closure) belongs to its module.
    The simulator's own time (``AdvanceTo``, ``Initialize``) is Drake's.
    """
    package_dir = os.path.dirname(os.path.realpath(sys.modules["auv_drake"].__file__))
    methods, table, memo = _block_methods(built), stats.stats, {}

    def owners(function, depth=0):
        """{block: fraction} of ``function``'s time."""
        if function in memo:
            return memo[function]
        real = function[0] if function[0] == "~" else os.path.realpath(function[0])
        in_package = real.startswith(package_dir)
        callers = table.get(function, (0, 0, 0, 0, {}))[4]
        python_callers = {c: v for c, v in callers.items() if c[0] != "~"}
        block = None
        if _is_drake_loop(function):
            block = DRAKE
        elif in_package:
            block = methods.get((real, function[1])) or STAGE_FUNCTIONS.get(function[2])
        if block is None and not python_callers:
            if in_package:
                block = MODULE_BLOCKS.get(os.path.basename(real), os.path.basename(real)[:-3])
            elif callers and all(map(_is_drake_loop, callers)):
                block = DRAKE
        if block is None and (not callers or depth > 30):
            block = "other"
        if block is not None:
            memo[function] = {block: 1.0}
            return memo[function]
        memo[function] = {"other": 1.0}  # cycle guard
        # This function's own time while called from each caller (calls, if too fast to time).
        weights = {c: v[2] for c, v in callers.items()}
        if not any(weights.values()):
            weights = {c: v[1] for c, v in callers.items()}
        total = sum(weights.values())
        result = {}
        for caller, weight in weights.items():
            share = weight / total if total > 0 else 1.0 / len(weights)
            for name, fraction in owners(caller, depth + 1).items():
                result[name] = result.get(name, 0.0) + share * fraction
        memo[function] = result
        return result

    seconds = {}
    for function, (_, _, own_time, _, _) in table.items():
        for block, fraction in owners(function).items():
            seconds[block] = seconds.get(block, 0.0) + own_time * fraction
    return dict(sorted(seconds.items(), key=lambda item: -item[1]))


def profile_run(scenario) -> dict:
    """A cProfile of one run (``build_run`` then ``simulate_run``: build included), grouped by
    block."""
    from auv_drake.simulation.run import build_run, simulate_run

    profiler = cProfile.Profile()
    profiler.enable()
    built = build_run(scenario)
    result = simulate_run(built)
    profiler.disable()
    stats = pstats.Stats(profiler)
    blocks = group_profile_by_block(stats, built)
    top = sorted(stats.stats.items(), key=lambda item: -item[1][2])[:15]
    return {
        "profiled_total_s": sum(blocks.values()),
        "sim_wall_time_s_profiled": result.metrics["sim_wall_time_s"],
        "derivative_evaluations": result.metrics["integrator"]["derivative_evaluations"],
        "blocks_s": blocks,
        "top_functions": [
            {"function": f"{os.path.basename(f[0])}:{f[1]}({f[2]})", "calls": v[1],
             "own_s": v[2], "cumulative_s": v[3]} for f, v in top],
    }


# -- printing ----------------------------------------------------------------------------------

def _fmt_list(values, digits=5):
    if values is None:
        return "-"
    return "[" + ", ".join(f"{v:.{digits}f}" for v in values) + "]"


def print_run(figures, stream=sys.stdout):
    print(f"  blocks                  {figures['block_implementation']}", file=stream)
    print(f"  build time              {figures['build_time_s']:.3f} s", file=stream)
    print(f"  simulation wall time    {figures['sim_wall_time_s']:.3f} s  for "
          f"{figures['simulated_time_s']:g} s simulated (cpu of the whole call "
          f"{figures['cpu_time_s']:.3f} s)", file=stream)
    print(f"  real-time factor        {figures['real_time_factor']:.1f}", file=stream)
    print(f"  integrator              {figures['scheme']} accuracy {figures['accuracy']:g}: "
          f"{figures['steps']} steps, {figures['derivative_evaluations']} derivative "
          f"evaluations", file=stream)
    print(f"  mean_abs_error          {_fmt_list(figures['mean_abs_error'])}  (bar "
          f"{_fmt_list(PAPER_MEAN_ABS_ERROR, 4)})", file=stream)
    print(f"  velocity rel. RMS >3 s  "
          f"{_fmt_list(figures['velocity_rms_error_relative_after_3s'], 4)}  (bar x, y <= "
          f"{VELOCITY_RELATIVE_RMS_BAR})", file=stream)
    print(f"  meets the bar           {figures['meets_bar']}  (status {figures['status']})",
          file=stream)


def print_profile(profile, stream=sys.stdout):
    total = profile["profiled_total_s"]
    evaluations = profile["derivative_evaluations"]
    print(f"  profiled run: {total:.2f} s under cProfile (its overhead inflates Python time); "
          f"{evaluations} derivative evaluations", file=stream)
    print(f"  {'block':52s} {'s':>7s} {'share':>6s} {'us/deriv.eval':>13s}", file=stream)
    for block, seconds in profile["blocks_s"].items():
        if seconds < 0.0005:
            continue
        print(f"  {block:52s} {seconds:7.3f} {100 * seconds / total:5.1f}% "
              f"{1e6 * seconds / max(evaluations, 1):13.1f}", file=stream)
    print("  top functions by own time:", file=stream)
    for entry in profile["top_functions"][:10]:
        print(f"    {entry['own_s']:7.3f} s own  {entry['cumulative_s']:7.3f} s cum  "
              f"{entry['calls']:8d} calls  {entry['function']}", file=stream)


def _step_label(row):
    if row.get("error_control", True):
        return f"{row['accuracy']:7.0e}" if row.get("accuracy") is not None else "default"
    step = row.get("max_step_size")
    return f"fixed {step:g}" if step is not None else "fixed"


def print_sweep_row(row, stream=sys.stdout):
    if row.get("status") == "timeout":
        print(f"  {row['scheme']:15s} {_step_label(row):>10s}  timed out after "
              f"{row['timeout_s']:.0f} s", file=stream)
        return
    velocity = row["velocity_rms_error_relative_after_3s"]
    print(f"  {row['scheme']:15s} {_step_label(row):>10s} {row['sim_wall_time_s']:8.2f} "
          f"{row['real_time_factor']:7.1f} {row['steps']:7d} {row['derivative_evaluations']:8d} "
          f"{_fmt_list(row['mean_abs_error'], 5):>28s} "
          f"{_fmt_list(velocity[:2] if velocity else None, 3):>15s} "
          f"{'yes' if row['meets_bar'] else 'NO':>4s}", file=stream)


# -- the sections -----------------------------------------------------------------------------

def run_benchmark(scenario="paper", duration=None, sections=None, quick=False, repeat=None,
                  seeds=4, workers=2, timeout=300.0, blocks="both", batch_sizes=BATCH_SIZES,
                  campaign_seeds=100, batch_timeout=3600.0, json_path=None,
                  out=sys.stdout) -> dict:
    """Run ``sections`` (default :func:`select_sections`) of ``scenario``, print each to ``out``
    and return the report (also written to ``json_path``); the arguments are the command line's
    (``diagrams/benchmark.py --help``)."""
    sections = select_sections(quick=quick) if sections is None else set(sections)
    repeat = repeat if repeat is not None else (1 if quick else 3)
    report = {"scenario": scenario, "cores": os.cpu_count(),
              "machine_load_1min": os.getloadavg()[0]}
    import_start = time.perf_counter()
    importlib.import_module("auv_drake.simulation.run")  # timed here, excluded from the run
    report["import_time_s"] = time.perf_counter() - import_start
    base = make_scenario(scenario, duration)
    print(f"benchmark: scenario {base.name!r}, {base.duration:g} s simulated, "
          f"{base.simulator.integration_scheme} accuracy {base.simulator.accuracy:g}, "
          f"{os.cpu_count()} cores, load {report['machine_load_1min']:.2f}; imports "
          f"{report['import_time_s']:.2f} s (excluded)", file=out)

    if "run" in sections:
        implementations = ("symbolic", "python") if blocks == "both" else (blocks,)
        report["run"] = {}
        for number, implementation in enumerate(implementations):
            best = best_of(repeat, make_scenario(scenario, duration, blocks=implementation))
            report["run"][implementation] = best
            print(f"\n1{'ab'[number] if len(implementations) > 1 else ''}. one run, "
                  f"{implementation} blocks (best of {repeat}; wall times "
                  f"{', '.join(f'{w:.3f}' for w in best['wall_times_s'])} s)", file=out)
            print_run(best, out)

    if "profile" in sections:
        report["profile"] = profile_run(make_scenario(scenario, duration, blocks="python"))
        print("\n2. time per block, python blocks (cProfile, own time charged to blocks)",
              file=out)
        print_profile(report["profile"], out)

    if "memory" in sections:
        figures = report["memory"] = in_fresh_process(run_job, (scenario, duration), timeout)
        print("\n3. peak memory of one run in a fresh process", file=out)
        if figures is None:
            print(f"  timed out after {timeout:.0f} s", file=out)
        else:
            print(f"  peak resident set size  {figures['max_rss_mb']:.0f} MB "
                  f"(imports, build, run, log and metrics)", file=out)

    if "sweep" in sections:
        points = (QUICK_SWEEP if quick else
                  [(s, a, True) for s in SWEEP_SCHEMES for a in SWEEP_ACCURACIES]
                  + [(s, None, False) for s in FIXED_STEP_SCHEMES])
        print("\n4. integrators and accuracies (each in a fresh process)", file=out)
        print(f"  {'scheme':15s} {'accuracy':>10s} {'wall s':>8s} {'RTF':>7s} {'steps':>7s} "
              f"{'evals':>8s} {'mean_abs_error [x, y, psi]':>28s} {'vel. rel x,y':>15s} "
              f"{'bar':>4s}", file=out)
        report["sweep"] = []
        for scheme, accuracy, error_control in points:
            row = in_fresh_process(
                run_job, (scenario, duration, None, scheme, accuracy, error_control), timeout)
            if row is None:
                row = {"scheme": scheme, "accuracy": accuracy, "error_control": error_control,
                       "status": "timeout", "timeout_s": timeout}
            report["sweep"].append(row)
            print_sweep_row(row, out)
            out.flush()

    if "campaign" in sections:
        jobs = [(scenario, duration, seed) for seed in range(seeds)]
        results, elapsed = parallel(run_job, jobs, workers)
        report["campaign"] = {
            "workers": workers, "runs": len(jobs), "elapsed_s": elapsed,
            "runs_per_minute": 60.0 * len(jobs) / elapsed, "results": results}
        print(f"\n5. campaign: {len(jobs)} seeds on {workers} worker processes", file=out)
        print(f"  {len(jobs)} runs in {elapsed:.1f} s (worker start-up and imports included): "
              f"{60.0 * len(jobs) / elapsed:.1f} runs per minute", file=out)
        for figures in results:
            print(f"  seed {figures['seed']}: wall {figures['sim_wall_time_s']:.2f} s, "
                  f"mean_abs_error {_fmt_list(figures['mean_abs_error'])}, meets the bar "
                  f"{figures['meets_bar']}", file=out)

    if "floor" in sections:
        print(f"\n6. the floor: a controller that computes nothing (target for RTF 100: "
              f"{TARGET_WALL_TIME_S} s)", file=out)
        print(f"  {'variant':72s} {'wall s':>7s} {'RTF':>6s} {'steps':>6s} {'evals':>6s}",
              file=out)
        report["floor"] = []
        for label, scheme, error_control, replace in (
                ("as built (real controller)", None, None, None),
                ("controller computes nothing", None, None, NullController),
                ("controller computes nothing, fixed-step explicit Euler", "explicit_euler",
                 False, NullController)):
            best = best_of(repeat, make_scenario(scenario, duration, scheme=scheme,
                                                 error_control=error_control),
                           {"controller": replace} if replace else None)
            best["variant"] = label
            report["floor"].append(best)
            print(f"  {label + ', ' + best['block_implementation'] + ' blocks':72s} "
                  f"{best['sim_wall_time_s']:7.3f} {best['real_time_factor']:6.1f} "
                  f"{best['steps']:6d} {best['derivative_evaluations']:6d}", file=out)

    if "batch" in sections:
        batch = report["batch"] = batch_section(scenario, base.duration, batch_sizes, workers,
                                                seeds, batch_timeout, out)
        if campaign_seeds > 0 and scenario == "paper":
            from auv_drake.studies.campaign_benchmark import measure_campaign_throughput

            for key in ("single_runs_per_minute", "best_runs_per_minute", "best_batch_size"):
                if key in batch:
                    batch[f"direct_{key}"] = batch.pop(key)
            print(f"\n7b. the {campaign_seeds}-seed paper campaign through auv-drake sweep",
                  file=out)
            batch.update(measure_campaign_throughput(
                seeds=campaign_seeds, workers=workers, duration=base.duration, stream=out))

    if "presets" in sections:
        report["presets"] = presets_section(duration, repeat, campaign_seeds, workers, out)

    if json_path:
        os.makedirs(os.path.dirname(os.path.abspath(json_path)), exist_ok=True)
        with open(json_path, "w") as handle:
            json.dump(report, handle, indent=2, default=str)
            handle.write("\n")
        print(f"\nwrote {json_path}", file=out)
    return report
