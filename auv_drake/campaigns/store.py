"""The results of a campaign: one flat row per run (:func:`metrics_row`) and the folder that keeps
them (:class:`ResultStore`).

A campaign folder holds ``results.jsonl``, one JSON line per finished run, appended and flushed
as each run ends (the record a resumed campaign reads), and ``results.csv`` / ``results.parquet``,
the table of the latest row of every run recorded in ``results.jsonl``, rebuilt from it and
rewritten atomically (at most every ``table_interval_s`` while runs come in, and at the end).
Parquet is written when pandas and pyarrow are installed (the ``campaign`` extra). A damaged
``results.jsonl`` line (not JSON, cut short, without ``run_id``) is skipped with a warning naming
the line; that run is redone. Files are created with the usual umask-respecting modes (0644).

:class:`CampaignLock` (``campaign.lock`` in the folder, ``fcntl.flock``) keeps a second campaign
out of a folder in use.
"""

import csv
import errno
import json
import math
import os
import time
import uuid
from typing import Dict, Iterable, List, Optional, Sequence

from auv_drake.model.streams import CURRENT_STDERR
from auv_drake.model.thruster_layout import default_num_thrusters
from auv_drake.model.validation import check_writable_folder, listed
from auv_drake.model.vehicle import DEFAULT_VEHICLE_NAME
from auv_drake.simulation.metrics import TIMING_METRICS

#: File names inside a campaign folder.
RESULTS_JSONL = "results.jsonl"
RESULTS_CSV = "results.csv"
RESULTS_PARQUET = "results.parquet"
LOCK_FILE = "campaign.lock"

#: Row statuses: "ok" and "diverged" are results; "failed" is a run that raised (``failure_kind``
#: "run", kept on resume unless --retry-failed) or whose worker was lost ("infrastructure":
#: always redone on resume).
FAILURE_RUN = "run"
FAILURE_INFRASTRUCTURE = "infrastructure"

#: Row columns that depend on the machine, not the simulation (left out of determinism checks).
TIMING_COLUMNS = TIMING_METRICS + ("run_wall_time_s", "worker")

#: Per-axis metrics of ``auv_drake.simulation.metrics`` copied into a row as NAME_x, NAME_y,
#: NAME_psi.
AXIS_METRICS = ("mean_abs_error", "std_error", "max_abs_error", "mean_abs_error_desired",
                "max_abs_error_desired", "velocity_rms_error_relative_after_3s")
AXES = ("x", "y", "psi")
#: Per-axis metrics copied the same way when the run has them (a logged pose estimate).
OPTIONAL_AXIS_METRICS = ("pose_estimate_mean_abs_error",)
#: Per-thruster effort metrics copied into a row as NAME_1 .. NAME_n (thrusters numbered as in
#: the paper; ODIN's n = 4), with the sum over thrusters as NAME_total.
THRUSTER_METRICS = ("thrust_rms", "thrust_total_variation_per_s", "thrust_at_limit_fraction")
#: Per-thruster metrics of runs with a loss estimate (the effectiveness estimator's, else the
#: EKF's loss states'; the EKF's beside the estimator's as observer_...), copied as NAME_1 ..
#: NAME_n when the run has them.
ESTIMATOR_THRUSTER_METRICS = ("effectiveness_estimate_final", "effectiveness_loss_final",
                              "effectiveness_mean_abs_error",
                              "observer_effectiveness_estimate_final",
                              "observer_effectiveness_mean_abs_error")
#: Scalar metrics copied into a row.
SCALAR_METRICS = ("saturation_fraction", "thrust_energy_proxy", "duration_s", "simulated_time_s",
                  "sim_wall_time_s", "build_time_s", "real_time_factor")
#: Scalar metrics copied when the run has them: a pose-sensor channel's deliveries and longest
#: gap, and when the vehicle lost actuation of an axis.
OPTIONAL_SCALAR_METRICS = ("position_fixes", "position_fix_gap_s", "heading_fixes",
                           "heading_fix_gap_s", "underactuated_after_s")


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
        "vehicle": spec.get("vehicle") or DEFAULT_VEHICLE_NAME,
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
    for name in OPTIONAL_AXIS_METRICS:
        if metrics.get(name) is not None:
            for axis, value in zip(AXES, metrics[name]):
                row[f"{name}_{axis}"] = _finite_or_none(value)
    for name in THRUSTER_METRICS:
        values = metrics.get(name)
        count = spec.get("num_thrusters") or default_num_thrusters()  # a run without metrics
        for index, value in enumerate(values or [None] * count, start=1):
            row[f"{name}_{index}"] = _finite_or_none(value)
        row[f"{name}_total"] = _finite_or_none(sum(values)) if values else None
    for name in SCALAR_METRICS:
        row[name] = _finite_or_none(metrics.get(name))
    for name in OPTIONAL_SCALAR_METRICS:
        if metrics.get(name) is not None:
            row[name] = _finite_or_none(metrics[name])
    if "fault_flags" in metrics:  # Runs with the effectiveness estimator: every flag raised.
        flags = metrics["fault_flags"]
        # A batch's monitor lists at most FAULT_FLAG_CAPACITY rises a vehicle and counts the
        # rest (fault_flags_dropped): the count stays every rise, the list the first ones.
        row["fault_flag_count"] = len(flags) + int(metrics.get("fault_flags_dropped", 0))
        row["fault_flags"] = json.dumps(flags)
    for name in ESTIMATOR_THRUSTER_METRICS:
        values = metrics.get(name)
        if values is not None:
            for index, value in enumerate(values, start=1):
                row[f"{name}_{index}"] = _finite_or_none(value)
    if "health" in metrics:  # The run's health verdict (ok, degraded, diverged) and why.
        row["health"] = metrics["health"]
        row["health_reasons"] = "; ".join(str(reason)
                                          for reason in metrics.get("health_reasons") or [])
    return row


def is_infrastructure_failure(row: dict) -> bool:
    """Whether ``row`` failed for a reason outside the run (a lost worker): such runs are always
    redone. Rows written before ``failure_kind`` existed say "worker failed:" in the message."""
    if row.get("status") != "failed":
        return False
    kind = row.get("failure_kind")
    if kind is not None:
        return kind == FAILURE_INFRASTRUCTURE
    return str(row.get("message", "")).startswith(("worker failed:", "worker lost"))


#: The files of a single run's folder (``auv-drake run``) that no campaign folder holds.
RUN_FOLDER_FILES = ("metrics.json", "scenario.yaml", "log.npz")


def prepare_campaign_folder(out_dir: str) -> str:
    """Create ``out_dir`` if needed and check that it is a writable folder and not a single
    run's folder, before any run (ValueError naming it otherwise)."""
    check_writable_folder(f"--out {out_dir}", out_dir)
    run_files = [name for name in RUN_FOLDER_FILES
                 if os.path.isfile(os.path.join(out_dir, name))]
    if run_files:
        raise ValueError(f"--out {out_dir}: holds a single run's results "
                         f"({', '.join(run_files)}), not a campaign's; choose an empty folder "
                         "or a campaign's folder (whose runs are resumed)")
    for name in (RESULTS_JSONL, RESULTS_CSV, RESULTS_PARQUET):
        path = os.path.join(out_dir, name)
        if os.path.isdir(path):
            raise ValueError(f"--out {out_dir}: {name} is a folder, not a file")
        if os.path.exists(path) and not os.access(path, os.W_OK):
            raise ValueError(f"--out {out_dir}: {name} is not writable")
    return out_dir


def refuse_foreign_folder(out_dir: str) -> None:
    """ValueError naming ``out_dir`` if it exists, holds files (other than hidden ones) and none
    of a campaign's own: ``auv-drake sweep``/``compare`` write only into an empty folder or a
    campaign's."""
    if not os.path.isdir(out_dir):
        return
    names = sorted(name for name in os.listdir(out_dir) if not name.startswith("."))
    if names and not set(names) & {RESULTS_JSONL, RESULTS_CSV, RESULTS_PARQUET, LOCK_FILE}:
        raise ValueError(f"--out {out_dir}: holds files that are not a campaign's "
                         f"({listed(names)}); "
                         "choose an empty folder or a campaign's folder (whose runs are "
                         "resumed)")


class CampaignLocked(ValueError):
    """Another campaign holds the folder's lock (a bad input: exit 2)."""


class CampaignLock:
    """An exclusive ``fcntl.flock`` on ``OUT/campaign.lock``, held while a campaign runs (a
    context manager). The lock file keeps the holder's pid for the message; the kernel drops the
    lock when the holder exits, however it exits."""

    def __init__(self, out_dir: str):
        self.path = os.path.join(out_dir, LOCK_FILE)
        self._fd = None

    def __enter__(self):
        import fcntl
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as error:
            holder = os.pread(fd, 200, 0).decode(errors="replace").strip()
            os.close(fd)
            if error.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise CampaignLocked(
                    f"--out {os.path.dirname(self.path)}: another campaign is running in this "
                    f"folder ({holder or 'holder unknown'}); wait for it, or give another --out"
                ) from None
            raise
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()} on {os.uname().nodename}, since "
                      f"{time.strftime('%Y-%m-%d %H:%M:%S')}\n".encode(), 0)
        self._fd = fd
        return self

    def __exit__(self, *exc):
        if self._fd is not None:
            os.close(self._fd)  # Closing drops the flock.
            self._fd = None
        return False


class ResultStore:
    """``results.jsonl`` (append-only record) and the CSV / Parquet tables of a campaign folder.

    ``stream``: where warnings about damaged lines go (None: silent). ``table_interval_s``: the
    tables are rewritten by :meth:`add` at most this often (:meth:`write_tables` always writes).
    """

    def __init__(self, out_dir: str, stream=CURRENT_STDERR, table_interval_s: float = 5.0):
        self.out_dir = prepare_campaign_folder(out_dir)
        self.stream = stream
        self.table_interval_s = table_interval_s
        self.jsonl_path = os.path.join(out_dir, RESULTS_JSONL)
        self.rows: Dict[str, dict] = {}  # run_id -> latest row, in order of first record
        self._offset = 0  # bytes of results.jsonl read so far
        self._lines = 0  # lines of results.jsonl read so far
        self._last_tables = -math.inf
        self._warned_parquet = False
        if os.path.exists(self.jsonl_path):
            with open(self.jsonl_path, "rb") as handle:
                data = handle.read()
            if data and not data.endswith(b"\n"):
                # The last line was cut short by an interruption: drop it (that run is redone),
                # so that the next record starts on a line of its own.
                cut = data.rfind(b"\n") + 1
                line = data.count(b"\n") + 1
                self._warn(f"line {line} is cut short "
                           f"({len(data) - cut} bytes); dropped (that run is redone)")
                with open(self.jsonl_path, "r+b") as handle:
                    handle.truncate(cut)
        self.refresh()

    def _warn(self, text: str) -> None:
        if self.stream is not None:
            print(f"campaign: warning: {self.jsonl_path} {text}", file=self.stream, flush=True)

    def refresh(self) -> None:
        """Read the lines appended to results.jsonl since the last read (by anyone)."""
        if not os.path.exists(self.jsonl_path):
            return
        with open(self.jsonl_path, "rb") as handle:
            handle.seek(self._offset)
            data = handle.read()
        end = data.rfind(b"\n") + 1  # Only whole lines; a line being written waits.
        self._offset += end
        for raw in data[:end].split(b"\n")[:-1]:
            self._lines += 1
            if not raw.strip():
                continue
            try:
                row = json.loads(raw)
            except (json.JSONDecodeError, UnicodeDecodeError):
                self._warn(f"line {self._lines} is not JSON (damaged or cut short); skipped "
                           "(that run is redone)")
                continue
            if not isinstance(row, dict) or not isinstance(row.get("run_id"), str) \
                    or not row["run_id"]:
                self._warn(f"line {self._lines} has no run_id; skipped")
                continue
            if not isinstance(row.get("status"), str):
                self._warn(f"line {self._lines} (run {row['run_id']}) has no status; skipped "
                           "(that run is redone)")
                continue
            self.rows[row["run_id"]] = row

    def done(self, run_id: str, retry_failed: bool = False, version: Optional[str] = None) -> bool:
        """Whether ``run_id`` is recorded (by code ``version``, if given; not as "failed" if
        ``retry_failed``; never if its worker was lost)."""
        row = self.rows.get(run_id)
        return (row is not None and not (retry_failed and row["status"] == "failed")
                and not is_infrastructure_failure(row)
                and (version is None or row.get("code_version") == version))

    def add(self, row: dict, order: Sequence[str] = ()) -> None:
        """Record one finished run (flushed to disk before returning); rewrite the tables if the
        last rewrite is ``table_interval_s`` old."""
        self.add_many([row], order)

    def add_many(self, rows: Sequence[dict], order: Sequence[str] = ()) -> None:
        """Record finished runs (a batch's rows) in one append, flushed to disk before returning;
        rewrite the tables if the last rewrite is ``table_interval_s`` old."""
        if not rows:
            return
        fd = os.open(self.jsonl_path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
        with os.fdopen(fd, "a") as handle:
            handle.write("".join(json.dumps(row) + "\n" for row in rows))
            handle.flush()
            os.fsync(handle.fileno())
        self.refresh()
        if time.monotonic() - self._last_tables >= self.table_interval_s:
            self.write_tables(order)

    def table(self, run_ids: Optional[Iterable[str]] = None) -> List[dict]:
        if run_ids is None:
            return list(self.rows.values())
        return [self.rows[run_id] for run_id in run_ids if run_id in self.rows]

    def write_tables(self, order: Sequence[str] = ()) -> Dict[str, str]:
        """Rebuild results.csv (and results.parquet when pandas and pyarrow are installed) from
        every run recorded in results.jsonl.

        Rows of the run ids in ``order`` come first, in that order; any others recorded in this
        folder (an earlier campaign's) follow in the order they were recorded. If Parquet cannot
        hold a value, a warning says so and results.parquet is removed (never left stale).
        """
        self.refresh()
        self._last_tables = time.monotonic()
        first = [run_id for run_id in order if run_id in self.rows]
        chosen = set(first)
        rest = [run_id for run_id in self.rows if run_id not in chosen]
        rows = self.table(first + rest)
        paths = {"csv": os.path.join(self.out_dir, RESULTS_CSV)}
        write_csv(rows, paths["csv"])
        try:
            import pandas  # noqa: F401
            import pyarrow  # noqa: F401
        except ImportError:
            return paths
        parquet = os.path.join(self.out_dir, RESULTS_PARQUET)
        try:
            write_parquet(rows, parquet)
        except Exception as error:  # E.g. an integer beyond 64 bits in an override column.
            if os.path.exists(parquet):
                os.remove(parquet)
            if not self._warned_parquet:
                self._warned_parquet = True
                self._warn(f"-> {RESULTS_PARQUET} not written ({type(error).__name__}: "
                           f"{error}); {RESULTS_CSV} and {RESULTS_JSONL} hold every row")
            return paths
        paths["parquet"] = parquet
        return paths


def _columns(rows: List[dict]) -> List[str]:
    columns = []
    for row in rows:
        for key in row:
            if key not in columns:
                columns.append(key)
    return columns


def _atomic_write(path: str, write) -> None:
    """Call ``write(temporary_path)``, then move the file onto ``path``; the temporary file is
    removed if anything fails. Created with mode 0666 & ~umask (mkstemp's 0600 would stick)."""
    directory = os.path.dirname(os.path.abspath(path))
    temporary = os.path.join(directory, f".tmp_{uuid.uuid4().hex[:12]}_{os.path.basename(path)}")
    os.close(os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
    try:
        write(temporary)
        os.replace(temporary, path)
    except BaseException:
        try:
            os.remove(temporary)
        except FileNotFoundError:
            pass
        raise


def write_csv(rows: List[dict], path: str) -> None:
    def write(temporary):
        with open(temporary, "w", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=_columns(rows), restval="")
            writer.writeheader()
            for row in rows:
                writer.writerow({key: "" if value is None else value
                                 for key, value in row.items()})
    _atomic_write(path, write)


def write_parquet(rows: List[dict], path: str) -> None:
    import pandas
    frame = pandas.DataFrame(rows, columns=_columns(rows))
    for column in frame.columns:
        if frame[column].dtype == object:
            # Mixed override values (numbers and strings) become strings; None stays missing.
            kinds = {type(value) for value in frame[column] if value is not None}
            if len(kinds) > 1:
                frame[column] = [None if value is None else str(value) for value in frame[column]]
    _atomic_write(path, lambda temporary: frame.to_parquet(temporary, index=False))
