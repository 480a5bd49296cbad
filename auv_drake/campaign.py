"""Campaigns: many runs (scenarios x seeds x parameter grids x controllers), on one machine or a
Dask cluster, into one results table; and the controller comparison built on them.

A campaign is a list of :class:`RunSpec`: each holds the complete YAML text of its scenario (every
override and the seed applied) and is keyed by ``run_id``, a hash of that text and the seed. A
worker builds its own diagram from the text (:func:`execute_run`), so nothing of Drake is ever
pickled, and the same text gives the same result bit for bit on any backend.

:func:`run_campaign` executes the runs not yet done:

- locally on a ``concurrent.futures.ProcessPoolExecutor`` (2 worker processes by default),
- in-process (``workers=0``, for debugging),
- or on a Dask distributed cluster (``scheduler="tcp://host:8786"`` or a ``distributed.Client``).

Results are written as they come: one JSON line per finished run in ``results.jsonl`` (the
record a resumed campaign reads), and ``results.csv`` / ``results.parquet`` rewritten after each
run (atomically). A diverged run (``status: diverged``) or a run that raised (``status:
failed``) is a row with its reason in ``message``, never the end of the campaign. Interrupted,
the same command resumes: runs whose ``run_id`` is in ``results.jsonl`` with this code's
``code_version`` (a hash of the package's source and Drake's version) are skipped; a run recorded
by other code is run again (its old row stays in ``results.jsonl``).

``auv-drake sweep`` and ``auv-drake compare`` are the command-line faces (:func:`add_commands`).
"""

import argparse
import copy
import dataclasses
import functools
import hashlib
import importlib.metadata
import itertools
import json
import math
import os
import sys
import tempfile
import time
import traceback
from typing import Dict, Iterable, List, Optional, Sequence

#: File names inside a campaign folder.
RESULTS_JSONL = "results.jsonl"
RESULTS_CSV = "results.csv"
RESULTS_PARQUET = "results.parquet"

#: Row columns that depend on the machine, not the simulation (left out of determinism checks).
TIMING_COLUMNS = ("sim_wall_time_s", "build_time_s", "real_time_factor", "run_wall_time_s",
                  "worker")

#: Per-axis metrics of ``auv_drake.metrics`` copied into a row as NAME_x, NAME_y, NAME_psi.
AXIS_METRICS = ("mean_abs_error", "std_error", "max_abs_error", "mean_abs_error_desired",
                "max_abs_error_desired", "velocity_rms_error_relative_after_3s")
AXES = ("x", "y", "psi")
#: Scalar metrics copied into a row.
SCALAR_METRICS = ("saturation_fraction", "duration_s", "simulated_time_s", "sim_wall_time_s",
                  "build_time_s", "real_time_factor")


@dataclasses.dataclass
class RunSpec:
    """One run of a campaign: the scenario text to simulate and what it is in the campaign."""

    # Hash of the scenario YAML and the seed (the key that makes resuming work).
    run_id: str
    # The scenario's name.
    scenario: str
    # Where the scenario came from (a built-in name or a file path).
    source: str
    controller_kind: str
    seed: int
    # The grid values applied, dotted key -> value.
    overrides: Dict[str, object]
    # The complete scenario as YAML (what a worker simulates).
    yaml_text: str

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


# -- building a campaign ---------------------------------------------------------------------

@functools.lru_cache(maxsize=None)
def code_version() -> str:
    """What produced a row: the first 12 hex digits of sha256 over every ``auv_drake/*.py``
    source (by name) and the installed Drake version. Recorded in each row; a resumed campaign
    reruns the runs another code version recorded."""
    package_dir = os.path.dirname(os.path.abspath(__file__))
    digest = hashlib.sha256()
    for name in sorted(os.listdir(package_dir)):
        if name.endswith(".py"):
            with open(os.path.join(package_dir, name), "rb") as handle:
                digest.update(name.encode() + b"\0" + handle.read() + b"\0")
    try:
        drake = importlib.metadata.version("drake")
    except importlib.metadata.PackageNotFoundError:
        drake = "unknown"
    digest.update(f"drake={drake}".encode())
    return digest.hexdigest()[:12]


def run_key(yaml_text: str, seed: int) -> str:
    """The run's key: the first 16 hex digits of sha256(seed, scenario YAML)."""
    return hashlib.sha256(f"seed={int(seed)}\n{yaml_text}".encode()).hexdigest()[:16]


def split_top_level(text: str, separator: str = ",") -> List[str]:
    """Split ``text`` at ``separator`` outside brackets: "1,[2,3],4" -> ["1", "[2,3]", "4"]."""
    parts, depth, current = [], 0, []
    for char in text:
        if char in "[{(":
            depth += 1
        elif char in "]})":
            depth -= 1
        if char == separator and depth == 0:
            parts.append("".join(current))
            current = []
        else:
            current.append(char)
    parts.append("".join(current))
    return [part.strip() for part in parts]


def parse_value(text: str):
    """A YAML scalar or flow list: "40" -> 40, "[5, 5, 5]" -> [5, 5, 5], "pid" -> "pid"."""
    from pydrake.common.yaml import yaml_load_data
    try:
        return yaml_load_data(data=f"value: {text}")["value"]
    except RuntimeError as error:
        raise ValueError(f"cannot read the value {text!r}: {error}") from None


def parse_assignment(text: str):
    """ "controller.k=20,40" -> ("controller.k", [20, 40])."""
    if "=" not in text:
        raise ValueError(f"--set {text!r}: expected KEY=VALUE[,VALUE...], e.g. controller.k=20,40")
    key, values = text.split("=", 1)
    key = key.strip()
    if not key:
        raise ValueError(f"--set {text!r}: empty key")
    parsed = [parse_value(value) for value in split_top_level(values)]
    if not parsed or any(value is None for value in parsed):
        raise ValueError(f"--set {text!r}: every value must be given")
    return key, parsed


def parse_seeds(text: str) -> List[int]:
    """ "0-99" -> 0..99; "1,5,7" -> [1, 5, 7]; "0-3,10" -> [0, 1, 2, 3, 10]."""
    seeds = []
    for part in split_top_level(text):
        try:
            if "-" in part:
                low, high = (int(value) for value in part.split("-", 1))
                if high < low:
                    raise ValueError
                seeds.extend(range(low, high + 1))
            else:
                seeds.append(int(part))
        except ValueError:
            raise ValueError(f"--seeds {text!r}: expected integers and ranges like 0-99,"
                             f"120") from None
    if any(seed < 0 for seed in seeds):
        raise ValueError(f"--seeds {text!r}: seeds must be >= 0")
    return seeds


def apply_override(scenario, key: str, value) -> None:
    """Set the dotted ``key`` (e.g. "controller.k", "faults[0].loss") of ``scenario`` to ``value``.

    The value is checked against the field's type like a YAML file is (ValueError naming the
    key); the ranges are checked later by ``Scenario.validate``.
    """
    from auv_drake.scenario import schema_fields, check_yaml_data

    target = scenario
    parts = key.split(".")
    for depth, part in enumerate(parts):
        name, index = part, None
        if part.endswith("]") and "[" in part:
            name, index_text = part[:-1].split("[", 1)
            try:
                index = int(index_text)
            except ValueError:
                raise ValueError(f"--set {key}: {part!r} has a bad index") from None
        fields = schema_fields(type(target))
        if name not in fields:
            where = ".".join(parts[:depth]) or "a scenario"
            raise ValueError(f"--set {key}: {name!r} is not a key of {where} "
                             f"(its keys are {', '.join(fields)})")
        last = depth == len(parts) - 1
        if index is not None:
            items = getattr(target, name)
            if not isinstance(items, list) or not -len(items) <= index < len(items):
                raise ValueError(f"--set {key}: {name} has no entry [{index}]")
            if last:
                raise ValueError(f"--set {key}: set a field of {name}[{index}], not the entry")
            target = items[index]
            continue
        if last:
            schema = fields[name]
            try:
                check_yaml_data(value, schema, key)
            except ValueError as error:
                raise ValueError(f"--set {error}") from None
            setattr(target, name, _coerce(value, schema))
        else:
            target = getattr(target, name)


def _coerce(value, schema):
    import typing
    origin = typing.get_origin(schema)
    if origin is list:
        (item,) = typing.get_args(schema)
        return [_coerce(entry, item) for entry in value]
    if schema is float:
        return float(value)
    if schema is int:
        return int(value)
    if dataclasses.is_dataclass(schema) and isinstance(value, dict):
        raise ValueError("set the fields of a nested config one by one (dotted keys)")
    return value


def expand_campaign(scenarios: Sequence[str], seeds: Optional[Sequence[int]] = None,
                    grid: Optional[Dict[str, Sequence]] = None,
                    duration: Optional[float] = None) -> List[RunSpec]:
    """Every combination of scenario x grid point x seed, as RunSpecs (duplicates dropped).

    ``scenarios``: built-in names or YAML files (``scenario.load_scenario``). ``seeds``: None runs
    each scenario at its own seed. ``grid``: dotted key -> values (``controller_kind`` is a key
    like any other). ``duration``: override every scenario's duration, s.
    """
    from auv_drake.scenario import load_scenario

    grid = dict(grid or {})
    keys = list(grid)
    specs, seen = [], set()
    for source in scenarios:
        base = load_scenario(source)
        for values in itertools.product(*(grid[key] for key in keys)):
            overrides = dict(zip(keys, values))
            for seed in (seeds if seeds is not None else [base.seed]):
                scenario = copy.deepcopy(base)
                for key, value in overrides.items():
                    apply_override(scenario, key, value)
                scenario.seed = int(seed)
                if duration is not None:
                    scenario.duration = float(duration)
                try:
                    scenario.validate()
                except ValueError as error:
                    described = ", ".join(f"{k}={v}" for k, v in overrides.items())
                    raise ValueError(f"{source} with {described or 'no overrides'}: {error}") \
                        from None
                text = scenario.to_yaml()
                run_id = run_key(text, seed)
                if run_id in seen:
                    continue
                seen.add(run_id)
                specs.append(RunSpec(run_id=run_id, scenario=scenario.name, source=source,
                                     controller_kind=scenario.controller_kind, seed=int(seed),
                                     overrides=overrides, yaml_text=text))
    return specs


# -- one run ---------------------------------------------------------------------------------

def _finite_or_none(value):
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def metrics_row(spec: dict, status: str, message: str, metrics: dict) -> dict:
    """A flat table row of one run: what it is, its status and its metrics."""
    row = {
        "run_id": spec["run_id"],
        "scenario": spec["scenario"],
        "source": spec["source"],
        "controller_kind": spec["controller_kind"],
        "seed": spec["seed"],
        "overrides": json.dumps(spec["overrides"], sort_keys=True),
        "status": status,
        "message": message,
    }
    for key, value in spec["overrides"].items():
        row[f"set:{key}"] = json.dumps(value) if isinstance(value, (list, dict)) else value
    for name in AXIS_METRICS:
        values = metrics.get(name) or [None] * 3
        for axis, value in zip(AXES, values):
            row[f"{name}_{axis}"] = _finite_or_none(value)
    for name in SCALAR_METRICS:
        row[name] = _finite_or_none(metrics.get(name))
    return row


def execute_run(spec: dict) -> dict:
    """Simulate one RunSpec (as a dict) and return its row; never raises.

    Top-level and free of Drake objects in its arguments and result, so that a process pool or a
    Dask worker can run it: the diagram is built here from ``spec["yaml_text"]``.
    """
    start = time.perf_counter()
    try:
        from auv_drake.scenario import load_scenario_text
        from auv_drake.simulation import run_scenario

        scenario = load_scenario_text(spec["yaml_text"], source=f"run {spec['run_id']}")
        result = run_scenario(scenario, progress_every=None)
        row = metrics_row(spec, result.status, result.message, result.metrics)
    except Exception as error:  # A failed run is a row, never the end of the campaign.
        last = traceback.extract_tb(error.__traceback__)[-1:]
        where = f" ({last[0].filename}:{last[0].lineno})" if last else ""
        row = metrics_row(spec, "failed", f"{type(error).__name__}: {error}{where}", {})
    row["run_wall_time_s"] = time.perf_counter() - start
    row["worker"] = f"{os.uname().nodename}:{os.getpid()}"
    row["code_version"] = code_version()
    return row


# -- the results store -----------------------------------------------------------------------

class ResultStore:
    """``results.jsonl`` (append-only record) and the CSV / Parquet tables of a campaign folder."""

    def __init__(self, out_dir: str):
        self.out_dir = out_dir
        os.makedirs(out_dir, exist_ok=True)
        self.jsonl_path = os.path.join(out_dir, RESULTS_JSONL)
        self.rows: Dict[str, dict] = {}  # run_id -> latest row, in order of first record
        if os.path.exists(self.jsonl_path):
            with open(self.jsonl_path) as handle:
                text = handle.read()
            if text and not text.endswith("\n"):
                # The last line was cut short by an interruption: drop it (that run is redone),
                # so that the next record starts on a line of its own.
                text = text[:text.rfind("\n") + 1]
                with open(self.jsonl_path, "w") as handle:
                    handle.write(text)
            for line in text.splitlines():
                line = line.strip()
                if not line:
                    continue
                try:
                    row = json.loads(line)
                except json.JSONDecodeError:
                    continue  # A damaged line: that run is redone.
                self.rows[row["run_id"]] = row

    def done(self, run_id: str, retry_failed: bool = False, version: Optional[str] = None) -> bool:
        """Whether ``run_id`` is recorded (by code ``version``, if given; not as "failed" if
        ``retry_failed``)."""
        row = self.rows.get(run_id)
        return (row is not None and not (retry_failed and row["status"] == "failed")
                and (version is None or row.get("code_version") == version))

    def add(self, row: dict, order: Sequence[str] = ()) -> None:
        """Record one finished run (flushed to disk before returning) and rewrite the tables."""
        with open(self.jsonl_path, "a") as handle:
            handle.write(json.dumps(row) + "\n")
            handle.flush()
            os.fsync(handle.fileno())
        self.rows[row["run_id"]] = row
        self.write_tables(order)

    def table(self, run_ids: Optional[Iterable[str]] = None) -> List[dict]:
        if run_ids is None:
            return list(self.rows.values())
        return [self.rows[run_id] for run_id in run_ids if run_id in self.rows]

    def write_tables(self, order: Sequence[str] = ()) -> Dict[str, str]:
        """Rewrite results.csv (and results.parquet when pandas and pyarrow are installed).

        Rows of the run ids in ``order`` come first, in that order; any others recorded in this
        folder (an earlier campaign's) follow in the order they were recorded.
        """
        first = [run_id for run_id in order if run_id in self.rows]
        rest = [run_id for run_id in self.rows if run_id not in set(first)]
        rows = self.table(first + rest)
        paths = {"csv": os.path.join(self.out_dir, RESULTS_CSV)}
        write_csv(rows, paths["csv"])
        try:
            import pandas  # noqa: F401
            import pyarrow  # noqa: F401
        except ImportError:
            return paths
        paths["parquet"] = os.path.join(self.out_dir, RESULTS_PARQUET)
        write_parquet(rows, paths["parquet"])
        return paths


def _columns(rows: List[dict]) -> List[str]:
    columns = []
    for row in rows:
        for key in row:
            if key not in columns:
                columns.append(key)
    return columns


def _atomic_path(path: str):
    directory = os.path.dirname(os.path.abspath(path))
    handle, temporary = tempfile.mkstemp(dir=directory, prefix=".tmp_",
                                         suffix=os.path.basename(path))
    os.close(handle)
    return temporary


def write_csv(rows: List[dict], path: str) -> None:
    import csv
    temporary = _atomic_path(path)
    with open(temporary, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=_columns(rows), restval="")
        writer.writeheader()
        for row in rows:
            writer.writerow({key: "" if value is None else value for key, value in row.items()})
    os.replace(temporary, path)


def write_parquet(rows: List[dict], path: str) -> None:
    import pandas
    frame = pandas.DataFrame(rows, columns=_columns(rows))
    for column in frame.columns:
        if frame[column].dtype == object:
            # Mixed override values (numbers and strings) become strings; None stays missing.
            kinds = {type(value) for value in frame[column] if value is not None}
            if len(kinds) > 1:
                frame[column] = [None if value is None else str(value) for value in frame[column]]
    temporary = _atomic_path(path)
    frame.to_parquet(temporary, index=False)
    os.replace(temporary, path)


# -- running a campaign ----------------------------------------------------------------------

class CampaignInterrupted(RuntimeError):
    """Ctrl-C during a campaign; the runs finished so far are recorded."""


class _Progress:
    """One line per finished run on stderr: count, status, what ran, its errors, time left."""

    def __init__(self, total: int, skipped: int, stream):
        self.total, self.skipped, self.stream = total, skipped, stream
        self.done = 0
        self.start = time.perf_counter()
        if stream is not None:
            print(f"campaign: {total + skipped} runs, {skipped} already done, {total} to run",
                  file=stream, flush=True)

    def __call__(self, row: dict):
        self.done += 1
        if self.stream is None:
            return
        elapsed = time.perf_counter() - self.start
        remaining = elapsed / self.done * (self.total - self.done)
        width = len(str(self.total))
        setting = " ".join(f"{key}={value}" for key, value in json.loads(row["overrides"]).items())
        errors = [row.get(f"mean_abs_error_{axis}") for axis in AXES]
        error_text = ("mean|e|=(" + ", ".join(f"{e:.2g}" for e in errors) + ")"
                      if all(e is not None for e in errors) else "")
        print(f"[{self.done:{width}d}/{self.total}] {row['status']:8s} {row['scenario']} "
              f"{row['controller_kind']} seed={row['seed']} {setting} {error_text} "
              f"({row.get('run_wall_time_s', 0):.1f} s; elapsed {_clock(elapsed)}, "
              f"left ~{_clock(remaining)})", file=self.stream, flush=True)


def _clock(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 60}:{seconds % 60:02d}"


def run_campaign(specs: Sequence[RunSpec], out_dir: str, workers: int = 2,
                 scheduler=None, retry_failed: bool = False, stream=sys.stderr) -> List[dict]:
    """Execute the runs of ``specs`` not yet recorded in ``out_dir``; return their rows in order.

    ``workers``: local worker processes (0: run in this process). ``scheduler``: a Dask scheduler
    address or a ``distributed.Client`` (then ``workers`` is ignored). ``retry_failed``: redo runs
    recorded as "failed" (diverged runs are results, and are not redone).
    Raises CampaignInterrupted on Ctrl-C after recording what had finished.
    """
    store = ResultStore(out_dir)
    version = code_version()
    todo = [spec for spec in specs if not store.done(spec.run_id, retry_failed, version)]
    stale = [spec for spec in todo if store.done(spec.run_id, retry_failed)]
    if stale and stream is not None:
        print(f"campaign: {len(stale)} recorded runs came from other code (code_version "
              f"{store.rows[stale[0].run_id].get('code_version')}; now {version}) and run again",
              file=stream, flush=True)
    progress = _Progress(len(todo), len(specs) - len(todo), stream)

    order = [spec.run_id for spec in specs]

    def record(row):
        store.add(row, order)
        progress(row)

    payloads = [spec.to_dict() for spec in todo]
    try:
        if not payloads:
            pass
        elif scheduler is not None:
            _run_dask(payloads, scheduler, record)
        elif workers <= 0:
            for payload in payloads:
                record(execute_run(payload))
        else:
            _run_processes(payloads, workers, record)
    except KeyboardInterrupt:
        store.write_tables(order)
        raise CampaignInterrupted(
            f"interrupted: {len(store.table([s.run_id for s in specs]))} of {len(specs)} runs "
            f"recorded in {store.jsonl_path}; run the same command again to resume") from None
    store.write_tables(order)
    return store.table(order)


def _worker_failure_row(payload: dict, error: BaseException) -> dict:
    """The row of a run whose worker died or could not return (the run itself never raises)."""
    row = metrics_row(payload, "failed", f"worker failed: {type(error).__name__}: {error}", {})
    row["run_wall_time_s"], row["worker"] = None, None
    row["code_version"] = code_version()
    return row


def _run_processes(payloads, workers, record):
    import concurrent.futures
    import multiprocessing

    # "spawn": a fresh interpreter per worker, never a fork of a process holding Drake objects.
    context = multiprocessing.get_context("spawn")
    executor = concurrent.futures.ProcessPoolExecutor(max_workers=workers, mp_context=context)
    try:
        futures = {executor.submit(execute_run, payload): payload for payload in payloads}
        for future in concurrent.futures.as_completed(futures):
            try:
                row = future.result()
            except Exception as error:  # A worker died: the run is recorded as failed.
                row = _worker_failure_row(futures[future], error)
            record(row)
    except BaseException:
        executor.shutdown(wait=False, cancel_futures=True)
        raise
    executor.shutdown(wait=True)


def _run_dask(payloads, scheduler, record):
    from distributed import Client, as_completed

    client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
    try:
        futures = {client.submit(execute_run, payload, pure=False): payload
                   for payload in payloads}
        try:
            for future in as_completed(list(futures)):
                try:
                    row = future.result()
                except Exception as error:  # E.g. KilledWorker: recorded as failed.
                    row = _worker_failure_row(futures[future], error)
                record(row)
        except BaseException:
            client.cancel(list(futures))
            raise
    finally:
        if client is not scheduler:
            client.close()


# -- the controller comparison ---------------------------------------------------------------

#: Columns of the comparison table: (row key, header).
COMPARISON_COLUMNS = (
    ("scenario", "scenario"), ("controller_kind", "controller"), ("status", "status"),
    ("mean_abs_error_x", "mean abs e_x (m)"), ("mean_abs_error_y", "mean abs e_y (m)"),
    ("mean_abs_error_psi", "mean abs e_psi (rad)"),
    ("max_abs_error_x", "max abs e_x (m)"), ("max_abs_error_y", "max abs e_y (m)"),
    ("max_abs_error_psi", "max abs e_psi (rad)"),
    ("mean_abs_error_desired_x", "mean abs x_d - x (m)"),
    ("mean_abs_error_desired_y", "mean abs y_d - y (m)"),
    ("mean_abs_error_desired_psi", "mean abs psi_d - psi (rad)"),
    ("saturation_fraction", "saturated fraction"),
)


def _format(value) -> str:
    if value is None or value == "":
        return "-"
    if isinstance(value, float):
        return f"{value:.3g}" if value != 0 else "0"
    return str(value)


def comparison_markdown(rows: List[dict]) -> str:
    """The comparison as a Markdown table (errors against the reference model, Eq. 26)."""
    headers = [header for _, header in COMPARISON_COLUMNS]
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for row in rows:
        cells = [_format(row.get(key)) for key, _ in COMPARISON_COLUMNS]
        if row.get("status") != "ok" and row.get("message"):
            cells[2] = f"{row['status']} ({row['message'][:60]})".replace("|", "/")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_comparison(rows: List[dict], out_dir: str, title: str = "") -> Dict[str, str]:
    """Write comparison.csv, comparison.md and comparison.png (bars of the mean errors)."""
    os.makedirs(out_dir, exist_ok=True)
    paths = {"csv": os.path.join(out_dir, "comparison.csv"),
             "markdown": os.path.join(out_dir, "comparison.md"),
             "plot": os.path.join(out_dir, "comparison.png")}
    table = [{header: row.get(key) for key, header in COMPARISON_COLUMNS} | {
        "message": row.get("message", "")} for row in rows]
    write_csv(table, paths["csv"])
    with open(paths["markdown"], "w") as handle:
        handle.write(comparison_markdown(rows))
    plot_comparison(rows, paths["plot"], title=title)
    return paths


def plot_comparison(rows: List[dict], path: str, title: str = "",
                    metric: str = "mean_abs_error") -> None:
    """Grouped bars: one panel per axis, one group per scenario, one bar per controller
    (log scale; a diverged or failed run is an empty slot marked with its status)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    scenarios = list(dict.fromkeys(row["scenario"] for row in rows))
    controllers = list(dict.fromkeys(row["controller_kind"] for row in rows))
    lookup = {(row["scenario"], row["controller_kind"]): row for row in rows}
    units = {"x": "m", "y": "m", "psi": "rad"}
    figure, axes = plt.subplots(3, 1, figsize=(max(7.0, 2.0 + 1.3 * len(scenarios)), 9.5),
                                sharex=True)
    width = 0.8 / max(len(controllers), 1)
    positions = np.arange(len(scenarios))
    for panel, axis_name in zip(axes, AXES):
        for index, controller in enumerate(controllers):
            heights, missing = [], []
            for scenario in scenarios:
                row = lookup.get((scenario, controller))
                value = row.get(f"{metric}_{axis_name}") if row else None
                ok = row is not None and row.get("status") == "ok" and value is not None
                heights.append(value if ok else np.nan)
                missing.append(None if ok else (row or {}).get("status", "missing"))
            x = positions - 0.4 + width * (index + 0.5)
            panel.bar(x, heights, width, label=controller)
            for xi, status in zip(x, missing):
                if status:
                    panel.annotate(status, (xi, 0.02), xycoords=("data", "axes fraction"),
                                   rotation=90, ha="center", va="bottom", fontsize=7)
        panel.set_yscale("log")
        panel.set_xticks(positions)
        panel.set_xticklabels(scenarios, rotation=20, ha="right", fontsize=8)
        panel.set_ylabel(f"{metric} {axis_name} [{units[axis_name]}]")
        panel.grid(True, axis="y", alpha=0.3, which="both")
    handles, labels = axes[0].get_legend_handles_labels()
    figure.legend(handles, labels, fontsize=8, ncol=min(len(controllers), 5),
                  loc="upper center", bbox_to_anchor=(0.5, 0.965))
    figure.suptitle(title or f"{metric} against the reference model, per controller", y=0.995)
    figure.tight_layout(rect=(0, 0, 1, 0.94))
    figure.savefig(path, dpi=120)
    plt.close(figure)


def compare(scenarios: Sequence[str], controllers: Sequence[str], out_dir: str,
            duration: Optional[float] = None, seed: Optional[int] = None, workers: int = 2,
            scheduler=None, stream=sys.stderr):
    """Run ``controllers`` x ``scenarios`` (a campaign over controller_kind; resumable) and write
    the comparison table and plot. Returns (rows, paths)."""
    from auv_drake.scenario import CONTROLLER_KINDS

    for kind in controllers:
        if kind not in CONTROLLER_KINDS:
            raise ValueError(f"--controllers: {kind!r} is not one of {CONTROLLER_KINDS}")
    specs = expand_campaign(scenarios, seeds=None if seed is None else [seed],
                            grid={"controller_kind": list(controllers)}, duration=duration)
    # The table and plot group rows by scenario name: two sources with one name would merge.
    sources_by_name = {}
    for spec in specs:
        sources_by_name.setdefault(spec.scenario, set()).add(spec.source)
    for name, sources in sources_by_name.items():
        if len(sources) > 1:
            raise ValueError(f"compare: {sorted(sources)} are all named {name!r}; give each "
                             "scenario file its own `name:`")
    rows = run_campaign(specs, out_dir, workers=workers, scheduler=scheduler, stream=stream)
    order = {kind: index for index, kind in enumerate(controllers)}
    scenario_order = {spec.scenario: index for index, spec in reversed(list(enumerate(specs)))}
    rows = sorted(rows, key=lambda row: (scenario_order[row["scenario"]],
                                         order[row["controller_kind"]]))
    return rows, write_comparison(rows, out_dir)


# -- distributions over seeds ---------------------------------------------------------------

#: The paper's reported mean absolute tracking errors with the fault [m, m, rad] (Sec. IV).
PAPER_MEAN_ABS_ERROR = (0.0042, 0.0031, 0.0012)


def seed_distribution(rows: List[dict],
                      metrics: Sequence[str] = ("mean_abs_error", "max_abs_error",
                                                "mean_abs_error_desired")) -> dict:
    """Statistics over the runs of ``rows`` (typically one scenario at many seeds).

    Returns {"runs", "status" (counts), "metrics": {NAME_axis: {mean, std, min, p50, p95, max}}}
    over the runs with status "ok" (std is the population standard deviation over seeds).
    """
    import numpy as np

    status = {}
    for row in rows:
        status[row["status"]] = status.get(row["status"], 0) + 1
    ok = [row for row in rows if row["status"] == "ok"]
    summary = {"runs": len(rows), "status": status, "metrics": {}}
    for name in metrics:
        for axis in AXES:
            column = f"{name}_{axis}"
            values = np.array([row[column] for row in ok if row.get(column) is not None])
            if values.size == 0:
                continue
            summary["metrics"][column] = {
                "mean": float(values.mean()), "std": float(values.std()),
                "min": float(values.min()), "p50": float(np.percentile(values, 50)),
                "p95": float(np.percentile(values, 95)), "max": float(values.max())}
    return summary


def seed_distribution_markdown(summary: dict) -> str:
    """The statistics of :func:`seed_distribution` as a Markdown table."""
    lines = ["| metric | mean | std | min | median | 95th pct | max |",
             "|---|---|---|---|---|---|---|"]
    for column, stats in summary["metrics"].items():
        lines.append(f"| {column} | " + " | ".join(
            _format(stats[key]) for key in ("mean", "std", "min", "p50", "p95", "max")) + " |")
    return "\n".join(lines) + "\n"


def plot_seed_distribution(rows: List[dict], path: str, title: str = "",
                           reference: Sequence[float] = PAPER_MEAN_ABS_ERROR) -> None:
    """Histograms of the mean absolute tracking error per axis over the "ok" runs, with the
    paper's reported values as dashed lines."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker
    import numpy as np

    ok = [row for row in rows if row["status"] == "ok"]
    units = {"x": "m", "y": "m", "psi": "rad"}
    figure, axes = plt.subplots(1, 3, figsize=(12, 3.8))
    for panel, axis_name, paper_value in zip(axes, AXES, reference):
        values = np.array([row[f"mean_abs_error_{axis_name}"] for row in ok])
        # Log axis: the spread over seeds and the paper's value can be an order of magnitude
        # apart.
        low, high = values.min(), values.max()
        bins = np.geomspace(low, high * (1 + 1e-9), 16) if high > low else 5
        panel.hist(values, bins=bins, color="tab:blue", alpha=0.8,
                   label=f"ours, {len(values)} seeds")
        panel.axvline(paper_value, color="k", ls="--", lw=1, label="paper (Sec. IV)")
        panel.set_xscale("log")
        panel.set_xlim(min(low, paper_value) / 1.3, max(high, paper_value) * 1.3)
        panel.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        panel.xaxis.set_major_formatter(matplotlib.ticker.LogFormatterSciNotation())
        panel.set_xlabel(f"mean abs error {axis_name} [{units[axis_name]}]")
        panel.grid(True, alpha=0.3, which="both")
    axes[0].set_ylabel("runs")
    axes[0].legend(fontsize=8)
    diverged = len(rows) - len(ok)
    figure.suptitle(title or f"Tracking error over seeds ({len(rows)} runs, {diverged} not ok)")
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


# -- command line ----------------------------------------------------------------------------

def _cmd_sweep(args) -> int:
    grid = dict(parse_assignment(text) for text in args.set or [])
    seeds = parse_seeds(args.seeds) if args.seeds else None
    specs = expand_campaign(args.scenarios, seeds=seeds, grid=grid, duration=args.duration)
    out_dir = args.out or os.path.join("runs", "sweep")
    try:
        rows = run_campaign(specs, out_dir, workers=args.workers, scheduler=args.scheduler,
                            retry_failed=args.retry_failed)
    except CampaignInterrupted as error:
        print(f"auv-drake sweep: {error}", file=sys.stderr)
        return 130
    counts = {}
    for row in rows:
        counts[row["status"]] = counts.get(row["status"], 0) + 1
    print(json.dumps({"runs": len(rows), "status": counts,
                      "results": os.path.join(out_dir, RESULTS_CSV)}, indent=2))
    return 0


def _cmd_compare(args) -> int:
    from auv_drake.scenario import CONTROLLER_KINDS
    controllers = (split_top_level(args.controllers) if args.controllers
                   else list(CONTROLLER_KINDS))
    out_dir = args.out or os.path.join("runs", "compare")
    try:
        rows, paths = compare(args.scenarios, controllers, out_dir, duration=args.duration,
                              seed=args.seed, workers=args.workers, scheduler=args.scheduler)
    except CampaignInterrupted as error:
        print(f"auv-drake compare: {error}", file=sys.stderr)
        return 130
    print(comparison_markdown(rows))
    print("wrote: " + ", ".join(paths.values()), file=sys.stderr)
    return 0


def _add_execution_arguments(parser):
    parser.add_argument("--out", help="campaign folder (results are kept there; rerun to resume)")
    parser.add_argument("--duration", type=float, help="override every scenario's duration, s")
    parser.add_argument("--workers", type=int, default=2,
                        help="local worker processes (default 2; 0 runs in this process)")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="run on this Dask distributed scheduler (e.g. tcp://host:8786)")


def add_commands(subparsers) -> None:
    """Add ``sweep`` and ``compare`` to the ``auv-drake`` command's sub-parsers."""
    sweep = subparsers.add_parser(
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
    _add_execution_arguments(sweep)
    sweep.set_defaults(func=_cmd_sweep)

    comparison = subparsers.add_parser(
        "compare", help="run controllers x scenarios; table (CSV, Markdown) and bar plot",
        description="Each scenario with each controller kind; writes comparison.csv, "
                    "comparison.md and comparison.png beside the campaign's results table.")
    comparison.add_argument("scenarios", nargs="+", help="built-in names or YAML files")
    comparison.add_argument("--controllers",
                            help="comma-separated controller kinds (default: all: adaptive_rnn, "
                                 "rnn_measured_velocity, pid, computed_torque, lqr)")
    comparison.add_argument("--seed", type=int, help="override every scenario's seed")
    _add_execution_arguments(comparison)
    comparison.set_defaults(func=_cmd_compare)


def main(argv=None) -> int:
    """``python -m auv_drake.campaign sweep|compare ...`` (the same as ``auv-drake ...``)."""
    parser = argparse.ArgumentParser(prog="auv-drake")
    add_commands(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ValueError as error:
        print(f"auv-drake: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
