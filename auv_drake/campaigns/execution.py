"""Executing a campaign: :func:`run_campaign` runs the RunSpecs not yet recorded in a campaign
folder and records each row in its :class:`~auv_drake.campaigns.store.ResultStore` as it comes.

Three executors:

- a local ``concurrent.futures.ProcessPoolExecutor`` (2 worker processes by default; "spawn", so
  no worker is a fork of a process holding Drake objects; each worker exits when its parent dies),
- in-process (``workers=0``, for debugging),
- a Dask distributed cluster (``scheduler="tcp://host:8786"`` or a ``distributed.Client``).

A diverged run (``status: diverged``) or a run that raised (``status: failed``, ``failure_kind:
run``) is a row with its reason in ``message``, never the end of the campaign. A run whose worker
died (killed, out of memory; a Dask ``KilledWorker``) is a "failed" row with the message "worker
lost: ..." and ``failure_kind: infrastructure``; the local pool is rebuilt and the campaign goes
on. The runs in flight on a worker that died are rerun one at a time (locally at once, on Dask
at the end), so that only a run that kills its worker alone is recorded as lost. If every
Dask worker is gone for ``worker_timeout_s`` with no run finishing, or the scheduler is lost,
:class:`WorkersLost` is raised after recording every finished row.

Batches: the runs to do are grouped (``batching.plan_batches``) into batches of runs
whose scenarios share a structure (equal ``simulation.batch.batch_key``); a batch is one task on
a local worker or on Dask, simulated in one call of ``simulation.batch.simulate_batch``
(:func:`execute_batch`), and each of its vehicles is a row exactly as a run alone would be (a
diverged vehicle is a "diverged" row with its time and reason). The size is automatic
(``batching.automatic_batch_sizes``) unless ``batch_size`` is given; ``batch_size=1`` runs every
run alone through :func:`execute_run`, the path of campaigns before batching. Runs whose scenario
``simulation.batch.batch_refusal`` refuses, and runs that no other run shares a structure with,
run alone; the campaign says once how many and why. If the batch runner raises, every run of
that batch is redone alone (a note says so); if a worker dies, each batch that was in flight is
rerun alone, and one that kills its worker again is rerun run by run, so that only a run that
kills its worker alone is recorded as lost.

Ctrl-C (``KeyboardInterrupt``; SIGTERM too under ``auv-drake``, see ``campaigns.stopping``)
stops a campaign at once: pool workers ignore SIGINT and SIGTERM themselves (a terminal's Ctrl-C
reaches the whole process group) and are killed by the campaign process, so the runs in flight
are dropped, not waited for; every delivered row is appended whole, and the tables are rewritten
from ``results.jsonl`` before :class:`CampaignInterrupted` is raised, whose message counts what
was recorded and what was in flight.

Interrupted, the same call resumes: runs whose ``run_id`` is recorded with this code's
``code_version`` are skipped; a run recorded by other code is run again (its old row stays in
``results.jsonl``), and so is a run whose worker was lost. One campaign at a time holds a folder
(:class:`~auv_drake.campaigns.store.CampaignLock`).

Test hook: a worker process (never the main process) whose run's ``run_id`` is in the
comma-separated environment variable ``AUV_DRAKE_TEST_KILL_WORKER_RUN_IDS`` kills itself with
SIGKILL before running it (how the tests stand in for a worker killed by the OOM killer).
"""

import collections
import contextlib
import multiprocessing
import os
import signal
import socket
import threading
import time
import traceback
from typing import Callable, List, Optional, Sequence

from auv_drake.campaigns import stopping
from auv_drake.campaigns.batching import parse_batch_size, plan_batches
from auv_drake.campaigns.progress import Progress
from auv_drake.campaigns.spec import RunSpec, code_version, run_scenarios
from auv_drake.campaigns.store import (
    FAILURE_INFRASTRUCTURE,
    FAILURE_RUN,
    CampaignLock,
    ResultStore,
    metrics_row,
    prepare_campaign_folder,
)
from auv_drake.model.streams import CURRENT_STDERR

#: The test hook's environment variable (see the module docstring).
KILL_WORKER_HOOK = "AUV_DRAKE_TEST_KILL_WORKER_RUN_IDS"
#: How long a Dask campaign waits with no worker and no run finishing before it stops, s.
DEFAULT_WORKER_TIMEOUT_S = 300.0
#: How long connecting to a Dask scheduler may take before the address is refused, s.
SCHEDULER_CONNECT_TIMEOUT_S = 5.0
#: The address schemes of Dask's comms (``distributed.comm``).
SCHEDULER_SCHEMES = ("tcp", "tls", "inproc", "ucx", "ws", "wss")


def _test_hook_kill(run_id: str) -> None:
    doomed = os.environ.get(KILL_WORKER_HOOK, "")
    if doomed and run_id in doomed.split(",") and multiprocessing.parent_process() is not None:
        os.kill(os.getpid(), signal.SIGKILL)


def execute_run(spec: dict) -> dict:
    """Simulate one RunSpec (as a dict) and return its row; never raises.

    Top-level and free of Drake objects in its arguments and result, so that a process pool or a
    Dask worker can run it: the scenario is loaded and the diagram built here
    (``spec.run_scenarios``).
    """
    _test_hook_kill(spec["run_id"])
    start = time.perf_counter()
    try:
        from auv_drake.simulation.run import run_scenario

        (scenario,) = run_scenarios([spec])
        result = run_scenario(scenario, progress_every=None)
        row = metrics_row(spec, result.status, result.message, result.metrics)
    except Exception as error:  # A failed run is a row, never the end of the campaign.
        last = traceback.extract_tb(error.__traceback__)[-1:]
        where = f" ({last[0].filename}:{last[0].lineno})" if last else ""
        row = metrics_row(spec, "failed", f"{type(error).__name__}: {error}{where}", {})
        row["failure_kind"] = FAILURE_RUN
    row["run_wall_time_s"] = time.perf_counter() - start
    row["worker"] = f"{os.uname().nodename}:{os.getpid()}"
    row["code_version"] = code_version()
    return row


def _batch_row(spec: dict, result, wall_time_s: float) -> dict:
    """The row of one vehicle of a batch: the columns of :func:`execute_run`'s row."""
    status, message = "ok", ""
    if result.diverged:
        status = "diverged"
        # The batch runner words it as the single run does ("simulation diverged at t = ... s:
        # <signal> ..."); only a result without that message is worded here.
        message = (result.metrics or {}).get("message") or ""
        if not message:
            when = (f"{result.divergence_time:.4f}" if result.divergence_time is not None
                    else "(unknown)")
            message = (f"simulation diverged at t = {when} s: "
                       f"{result.divergence_reason or 'no reason given'}")
    dropped = (result.metrics or {}).get("fault_flags_dropped")
    if dropped:  # the batch monitor's event table was full: the row lists the first rises only
        message = "; ".join(part for part in (message, (
            f"fault_flags lists the first {len(result.metrics['fault_flags'])} rises only "
            f"(the batch's table); {dropped} later ones are counted in fault_flag_count, not "
            f"listed: rerun it with --batch-size 1 for the list")) if part)
    row = metrics_row(spec, status, message, result.metrics or {})
    row["run_wall_time_s"] = wall_time_s
    row["worker"] = f"{os.uname().nodename}:{os.getpid()}"
    row["code_version"] = code_version()
    return row


def execute_batch(specs: Sequence[dict]) -> dict:
    """Simulate RunSpecs (as dicts) whose scenarios share a structure as one batch
    (``simulation.batch.simulate_batch``, without full logs); return ``{"rows": [their rows, in
    order], "notes": [lines for the user]}``. Never raises (bar Ctrl-C).

    Each row's ``run_wall_time_s`` is its share of the batch's wall time (the batch's over its
    runs). If the batch cannot be built or simulated (the runner raises, or returns a result
    count other than the run count), every run of it is redone alone (:func:`execute_run`) and a
    note says so: no run of a batch is lost with it.
    """
    for spec in specs:
        _test_hook_kill(spec["run_id"])
    start = time.perf_counter()
    try:
        from auv_drake.simulation.batch import simulate_batch

        scenarios = run_scenarios(specs)
        results = simulate_batch(scenarios)
        if len(results) != len(specs):
            raise RuntimeError(f"simulate_batch returned {len(results)} results for "
                               f"{len(specs)} scenarios")
        share = (time.perf_counter() - start) / len(specs)
        rows = [_batch_row(spec, result, share) for spec, result in zip(specs, results)]
    except Exception as error:  # The batch failed: each of its runs alone gets its own row.
        last = traceback.extract_tb(error.__traceback__)[-1:]
        where = f" ({last[0].filename}:{last[0].lineno})" if last else ""
        note = (f"campaign: a batch of {len(specs)} runs ({specs[0]['scenario']} seed "
                f"{specs[0]['seed']} ...) failed ({type(error).__name__}: {error}{where}); "
                "its runs were redone one at a time")
        return {"rows": [execute_run(spec) for spec in specs], "notes": [note]}
    return {"rows": rows, "notes": []}


def execute_item(specs: Sequence[dict]) -> dict:
    """One task of a campaign: a single run (:func:`execute_run`) or a batch
    (:func:`execute_batch`); ``{"rows": [...], "notes": [...]}``. Never raises (bar Ctrl-C)."""
    if len(specs) == 1:
        return {"rows": [execute_run(specs[0])], "notes": []}
    return execute_batch(specs)


class CampaignInterrupted(RuntimeError):
    """Ctrl-C during a campaign; the runs finished so far are recorded."""


class WorkersLost(RuntimeError):
    """The Dask scheduler, or every Dask worker, was lost; the runs finished so far are
    recorded (``auv-drake sweep`` exits 4)."""


def check_scheduler_address(address) -> str:
    """``address`` if it has the form of a Dask scheduler address, ``SCHEME://HOST:PORT`` (a
    scheme of ``SCHEDULER_SCHEMES``; ``inproc://`` takes any rest) or ``HOST:PORT``; ValueError
    naming it otherwise (checked before any connection is tried)."""
    expected = "expected SCHEME://HOST:PORT or HOST:PORT, e.g. tcp://127.0.0.1:8786"
    if not isinstance(address, str) or not address:
        raise ValueError(f"--scheduler {address!r}: empty ({expected})")
    if any(character.isspace() for character in address):
        raise ValueError(f"--scheduler {address!r}: holds white space ({expected})")
    scheme, separator, rest = address.partition("://")
    if not separator:
        scheme, rest = None, address
    elif scheme not in SCHEDULER_SCHEMES:
        raise ValueError(f"--scheduler {address!r}: unknown scheme {scheme!r} (one of "
                         f"{', '.join(SCHEDULER_SCHEMES)}; {expected})")
    if scheme == "inproc":
        if not rest:
            raise ValueError(f"--scheduler {address!r}: no address after inproc://")
        return address
    host, colon, port = rest.rpartition(":")
    if not colon or not host or "/" in rest or (":" in host and not (
            host.startswith("[") and host.endswith("]"))):
        raise ValueError(f"--scheduler {address!r}: no HOST:PORT ({expected})")
    if not (port.isdigit() and 1 <= int(port) <= 65535):
        raise ValueError(f"--scheduler {address!r}: port {port!r} is not a number in 1..65535")
    return address


def connect_scheduler(address: str, timeout_s: float = SCHEDULER_CONNECT_TIMEOUT_S):
    """A ``distributed.Client`` on ``address``; ValueError naming the address if it is not one
    (:func:`check_scheduler_address`) or cannot be reached within ``timeout_s``."""
    check_scheduler_address(address)
    try:
        from distributed import Client
    except ImportError:
        raise ValueError("--scheduler needs dask distributed: pip install -e \".[campaign]\"") \
            from None
    unreachable = _tcp_unreachable(address, timeout_s)
    if unreachable:
        raise ValueError(f"--scheduler {address}: cannot connect ({unreachable})")
    try:
        return Client(address, timeout=timeout_s, set_as_default=False)
    except Exception as error:  # OSError / TimeoutError (refused, unreachable), bad address.
        _drop_unborn_client(error, Client)
        reason = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise ValueError(f"--scheduler {address}: cannot connect within {timeout_s:g} s "
                         f"({reason})") from None


def _tcp_unreachable(address: str, timeout_s: float) -> Optional[str]:
    """Why a plain TCP scheduler address (``tcp://HOST:PORT`` or ``HOST:PORT``) takes no
    connection, found by opening one (a refused port answers at once, where Dask's Client would
    retry until its timeout), or None: reachable, or another scheme, which Dask tries."""
    scheme, separator, rest = address.partition("://")
    if separator and scheme != "tcp":
        return None
    host, _, port = (rest if separator else address).rpartition(":")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s):
            return None
    except socket.gaierror as error:
        return f"unknown host {host!r}: {error.strerror or error}"
    except (socket.timeout, TimeoutError):
        return f"no answer within {timeout_s:g} s"
    except OSError as error:
        return error.strerror or type(error).__name__


def _drop_unborn_client(error: BaseException, client_type) -> None:
    """Close the half-made Client a failed constructor leaves (found in ``error``'s traceback)
    without talking to any scheduler: its ``__del__`` would otherwise wait on its event loop
    and print a traceback at exit."""
    frame_tb = error.__traceback__
    while frame_tb is not None:
        client = frame_tb.tb_frame.f_locals.get("self")
        if isinstance(client, client_type):
            try:  # Client's own attributes: what its close() ends with, minus the talk.
                client.status = "closed"
                client._loop_runner.stop()
            except Exception:  # Nothing more to let go of.
                pass
            return
        frame_tb = frame_tb.tb_next


def run_campaign(specs: Sequence[RunSpec], out_dir: str, workers: int = 2,
                 scheduler=None, retry_failed: bool = False, stream=CURRENT_STDERR,
                 on_row: Optional[Callable[[dict], None]] = None,
                 worker_timeout_s: float = DEFAULT_WORKER_TIMEOUT_S,
                 batch_size: Optional[int] = None) -> List[dict]:
    """Execute the runs of ``specs`` not yet recorded in ``out_dir``; return their rows in order.

    ``workers``: local worker processes (0: run in this process). ``scheduler``: a Dask scheduler
    address or a ``distributed.Client`` (then ``workers`` is ignored). ``retry_failed``: redo runs
    recorded as "failed" (diverged runs are results, and are not redone; runs whose worker was
    lost are always redone). ``stream``: where the progress lines go (None: silent). ``on_row``:
    called with each row as it is recorded (runs skipped as already done are not reported).
    ``worker_timeout_s``: on Dask, how long to wait with no worker and no run finishing.
    ``batch_size``: None for the automatic size (see the module doc), 1 to run every run alone.

    Raises ValueError (bad batch size, bad folder, folder locked by another campaign, scheduler
    unreachable) before any run; CampaignInterrupted on Ctrl-C and WorkersLost when Dask loses
    its workers or scheduler, both after recording what had finished.
    """
    batch_size = parse_batch_size(batch_size, "batch_size")
    prepare_campaign_folder(out_dir)
    if not isinstance(scheduler, str):
        with CampaignLock(out_dir):
            return _run_locked(specs, out_dir, workers, scheduler, retry_failed, stream, on_row,
                               worker_timeout_s, None, batch_size)
    with _quiet_distributed():
        client = connect_scheduler(scheduler)
        try:
            with CampaignLock(out_dir):
                return _run_locked(specs, out_dir, workers, client, retry_failed, stream,
                                   on_row, worker_timeout_s, scheduler, batch_size)
        finally:
            try:
                client.close(timeout=2)
            except Exception:  # The scheduler may be gone; nothing to close cleanly.
                pass


@contextlib.contextmanager
def _quiet_distributed():
    """Dask distributed's own log lines (a lost scheduler's reconnection errors and
    tracebacks) silenced for a campaign on a scheduler given by address: what went wrong is
    said once, in WorkersLost or the connection's ValueError."""
    import logging

    try:
        import distributed  # noqa: F401  (its logging configuration comes with it)
    except ImportError:  # connect_scheduler says so.
        pass
    names = ["distributed"] + [name for name in logging.root.manager.loggerDict
                               if name.startswith("distributed.")]
    # Each one: dask's configuration gives some (distributed.client) levels of their own.
    loggers = {name: logging.getLogger(name) for name in names}
    levels = {name: logger.level for name, logger in loggers.items()}
    for logger in loggers.values():
        logger.setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        for name, logger in loggers.items():
            logger.setLevel(levels[name])


def _run_locked(specs, out_dir, workers, client, retry_failed, stream, on_row,
                worker_timeout_s, address, batch_size):
    store = ResultStore(out_dir, stream=stream)
    order = [spec.run_id for spec in specs]

    def recorded():
        return len(store.table(order))

    flight = _Flight()
    try:
        _execute(specs, store, order, flight, workers, client, retry_failed, stream, on_row,
                 worker_timeout_s, address, batch_size)
    except KeyboardInterrupt:
        # The tables are rebuilt from results.jsonl whole: a further Ctrl-C waits for them.
        with stopping.held(reraise=False):
            store.write_tables(order)
        lost = (f" (the {flight.runs()} runs in flight were stopped and not recorded)"
                if flight.runs() else "")
        raise CampaignInterrupted(
            f"{stopping.stopped_by()}: {recorded()} of {len(specs)} runs recorded in "
            f"{store.jsonl_path} and its tables{lost}; run the same command again to resume"
        ) from None
    except WorkersLost as error:
        with stopping.held(reraise=False):
            store.write_tables(order)
        raise WorkersLost(f"{error}; {recorded()} of {len(specs)} runs recorded in "
                          f"{store.jsonl_path}; run the same command again to resume") from None
    with stopping.held():
        store.write_tables(order)
    return store.table(order)


def _execute(specs, store, order, flight, workers, client, retry_failed, stream, on_row,
             worker_timeout_s, address, batch_size):
    """The body of :func:`_run_locked`: the runs not recorded in ``store``, delivered to it."""
    version = code_version()
    todo = [spec for spec in specs if not store.done(spec.run_id, retry_failed, version)]
    stale = [spec for spec in todo if store.done(spec.run_id, retry_failed)]
    if stale and stream is not None:
        print(f"campaign: {len(stale)} recorded runs came from other code (code_version "
              f"{store.rows[stale[0].run_id].get('code_version')}; now {version}) and run again",
              file=stream, flush=True)
    progress = Progress(len(todo), len(specs) - len(todo), stream)

    def deliver(output):
        # Every row of a task is on disk before anything else happens (a Ctrl-C in a progress
        # line or in on_row must not lose the rest of a batch), and whole: a Ctrl-C while the
        # rows are appended or the tables rewritten waits for the end of it.
        with stopping.held():
            store.add_many(output["rows"], order)
        stopping.raise_if_received()
        for note in output["notes"]:
            if stream is not None:
                print(note, file=stream, flush=True)
        for row in output["rows"]:
            progress(row)
            if on_row is not None:
                on_row(row)

    slots = (_dask_thread_count(client) if client is not None else workers) or 1
    plan = plan_batches(todo, max(slots, 1), batch_size)
    if stream is not None:
        for line in plan.describe():
            print(line, file=stream, flush=True)
    # Each item's payloads are built as it is submitted (a payload holds its scenario's text).
    items = ([todo[index].to_dict() for index in item] for item in plan.items)
    if not todo:
        return
    if client is not None:
        _run_dask(items, client, deliver, worker_timeout_s, address, stream, flight)
    elif workers <= 0:
        for item in items:
            flight.items = {None: item}
            output = execute_item(item)
            flight.items = {}
            deliver(output)
    else:
        _run_processes(items, workers, deliver, stream, flight)


class _Flight:
    """The items (lists of payloads) submitted and not yet delivered, by future (for the
    interruption's message)."""

    def __init__(self):
        self.items = {}

    def runs(self) -> int:
        return sum(len(item) for item in self.items.values())


def _worker_lost_row(payload: dict, error: BaseException) -> dict:
    """The row of a run whose worker died (an infrastructure failure: redone on resume)."""
    row = metrics_row(payload, "failed", f"worker lost: {type(error).__name__}: {error}", {})
    row["failure_kind"] = FAILURE_INFRASTRUCTURE
    row["run_wall_time_s"], row["worker"] = None, None
    row["code_version"] = code_version()
    return row


def _worker_failure_row(payload: dict, error: BaseException) -> dict:
    """The row of a run whose worker could not return its result (e.g. it did not pickle)."""
    row = metrics_row(payload, "failed", f"worker failed: {type(error).__name__}: {error}", {})
    row["failure_kind"] = FAILURE_RUN
    row["run_wall_time_s"], row["worker"] = None, None
    row["code_version"] = code_version()
    return row


def _rows_output(item: Sequence[dict], make_row, error: BaseException) -> dict:
    """An item's output when its worker returned nothing: one such row for each of its runs."""
    return {"rows": [make_row(payload, error) for payload in item], "notes": []}


# -- local process pool ------------------------------------------------------------------------

_STARTED = None  # In a pool worker: the queue on which it announces each run it starts.


def _watch_parent(parent_pid: int, period_s: float = 1.0) -> None:
    while True:
        time.sleep(period_s)
        if os.getppid() != parent_pid:  # Reparented: the campaign process is gone.
            os._exit(1)


def _initialize_worker(parent_pid: int, started) -> None:
    """Pool worker start-up: a daemon thread ends the worker when its parent dies (a SIGKILLed
    campaign leaves no orphan simulating on), and runs are announced on ``started``."""
    global _STARTED
    stopping.ignore_in_worker()  # The campaign process handles Ctrl-C and ends its workers.
    stopping.guard_broken_pipes()
    _STARTED = started
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True,
                     name="auv-drake-parent-watch").start()


def _pool_execute_item(item: List[dict]) -> dict:
    if _STARTED is not None:
        _STARTED.put(item[0]["run_id"])
    return execute_item(item)


def make_worker_pool(workers: int, started=None):
    """A "spawn" ProcessPoolExecutor whose workers exit when this process dies."""
    import concurrent.futures

    # "spawn": a fresh interpreter per worker, never a fork of a process holding Drake objects.
    context = multiprocessing.get_context("spawn")
    return concurrent.futures.ProcessPoolExecutor(
        max_workers=workers, mp_context=context, initializer=_initialize_worker,
        initargs=(os.getpid(), started))


def _kill_workers(executor) -> None:
    """End a pool's worker processes at once (SIGKILL: they ignore SIGINT and SIGTERM), so that
    an interrupted campaign does not wait for the runs in flight (``kill_workers`` from Python
    3.14 on; before it, the executor's own table of processes)."""
    if hasattr(executor, "kill_workers"):
        executor.kill_workers()
        return
    for process in list((getattr(executor, "_processes", None) or {}).values()):
        try:
            process.kill()
        except (OSError, ValueError, AttributeError):
            pass


def _run_pool(queue, workers, deliver, flight):
    """Run the items of ``queue`` (a deque of lists of payloads, consumed) on a fresh pool,
    passing each item's output to ``deliver``. Returns None when all finished, or, if a worker
    died, (items in flight that had started, items not started).
    """
    import concurrent.futures
    from concurrent.futures.process import BrokenProcessPool

    started_queue = multiprocessing.get_context("spawn").SimpleQueue()
    executor = make_worker_pool(workers, started_queue)
    in_flight = flight.items = {}
    broken = None
    try:
        while queue or in_flight:
            while queue and len(in_flight) < workers + 2 and broken is None:
                item = queue.popleft()
                with stopping.blocked():  # A worker started here starts with them blocked.
                    in_flight[executor.submit(_pool_execute_item, item)] = item
            if not in_flight:
                break
            done, _ = concurrent.futures.wait(list(in_flight),
                                              return_when=concurrent.futures.FIRST_COMPLETED)
            for future in done:
                item = in_flight.pop(future)
                try:
                    output = future.result()
                except BrokenProcessPool as error:
                    broken = broken or error
                    in_flight[future] = item  # Sorted out below.
                    continue
                except Exception as error:
                    output = _rows_output(item, _worker_failure_row, error)
                deliver(output)
            if broken is not None:
                break
    except BaseException:
        _kill_workers(executor)
        executor.shutdown(wait=False, cancel_futures=True)
        raise
    if broken is None:
        executor.shutdown(wait=True)
        return None
    executor.shutdown(wait=False, cancel_futures=True)
    for future, item in list(in_flight.items()):
        if future.done() and not future.cancelled() and future.exception() is None:
            deliver(future.result())  # Finished before the pool broke.
            del in_flight[future]
    started = set()
    while not started_queue.empty():
        started.add(started_queue.get())
    unfinished = list(in_flight.values())
    return ([item for item in unfinished if item[0]["run_id"] in started],
            [item for item in unfinished if item[0]["run_id"] not in started])


def _rerun_alone(item, deliver, flight) -> None:
    """Rerun an item that was in flight when a worker died on a pool of one; a batch that kills
    its worker again is rerun run by run, and a run that does is recorded as lost."""
    from concurrent.futures.process import BrokenProcessPool

    if _run_pool(collections.deque([item]), 1, deliver, flight) is None:
        return
    if len(item) > 1:
        for payload in item:
            _rerun_alone([payload], deliver, flight)
        return
    deliver(_rows_output(item, _worker_lost_row, BrokenProcessPool(
        "its worker process died (killed, or out of memory) while running it")))


def _run_processes(items, workers, deliver, stream, flight):
    """Run on a pool of ``workers`` processes; when a worker dies, rerun the items (runs or
    batches) that were in flight alone (:func:`_rerun_alone`), then go on with a new pool."""
    queue = collections.deque(items)
    while queue:
        outcome = _run_pool(queue, workers, deliver, flight)
        if outcome is None:
            return
        suspects, not_started = outcome
        queue.extendleft(reversed(not_started))
        if stream is not None:
            runs = sum(len(item) for item in suspects)
            print(f"campaign: a worker process died; rerunning the {runs} runs in flight "
                  f"({len(suspects)} tasks) one task at a time, then a new pool goes on",
                  file=stream, flush=True)
        for item in suspects:
            _rerun_alone(item, deliver, flight)


# -- Dask ----------------------------------------------------------------------------------------

def _dask_thread_count(client) -> int:
    """Threads of the workers the scheduler knows now (0 if it cannot be asked)."""
    try:
        return sum(client.nthreads().values())
    except Exception:  # The scheduler is unreachable: as good as no workers.
        return 0


def _item_id(item) -> tuple:
    return tuple(payload["run_id"] for payload in item)


def _run_dask(items, client, deliver, worker_timeout_s, address, stream, flight):
    from distributed.client import FutureCancelledError

    try:
        from distributed import KilledWorker
    except ImportError:  # Older distributed.
        from distributed.scheduler import KilledWorker

    where = address or getattr(getattr(client, "scheduler", None), "address", "the scheduler")
    queue = collections.deque(items)
    # Items (runs or batches) that were on a worker that died (Dask blames every task it was
    # processing): rerun at the end one at a time, a batch that dies again run by run, so that
    # only a run that kills its worker alone is recorded as lost.
    suspects, isolated = collections.deque(), set()
    in_flight = flight.items = {}
    last_progress = time.monotonic()
    no_workers_since = None
    last_check = -float("inf")
    threads = _dask_thread_count(client)
    try:
        while queue or in_flight or suspects:
            window = max(4, 2 * threads)
            while queue and len(in_flight) < window:
                item = queue.popleft()
                in_flight[client.submit(execute_item, item, pure=False)] = item
            if not queue and not in_flight and suspects:
                item = suspects.popleft()
                isolated.add(_item_id(item))
                in_flight[client.submit(execute_item, item, pure=False)] = item
            done = [future for future in in_flight if future.done()]
            for future in done:
                item = in_flight.pop(future)
                if future.status == "cancelled":
                    if client.status != "running":
                        queue.appendleft(item)
                        raise WorkersLost(f"lost the Dask scheduler at {where}")
                    queue.appendleft(item)  # Cancelled by someone else: submit again.
                    continue
                try:
                    # A finished task's rows live on its worker: if that worker is gone before
                    # they are fetched (every worker lost), the fetch would wait forever.
                    output = future.result(timeout=worker_timeout_s)
                except TimeoutError:
                    queue.appendleft(item)  # Submitted again; with no worker, the wait below.
                    continue
                except KilledWorker as error:
                    if _item_id(item) not in isolated:
                        suspects.append(item)
                        continue
                    if len(item) > 1:  # A batch killed its worker alone: run by run now.
                        suspects.extend([payload] for payload in item)
                        continue
                    output = _rows_output(item, _worker_lost_row, error)
                except (FutureCancelledError, OSError) as error:
                    if client.status != "running":
                        raise WorkersLost(f"lost the Dask scheduler at {where}") from None
                    output = _rows_output(item, _worker_lost_row, error)
                except Exception as error:
                    output = _rows_output(item, _worker_failure_row, error)
                deliver(output)
                last_progress = time.monotonic()
            if done:
                continue
            now = time.monotonic()
            if now - last_check >= 1.0:
                last_check = now
                if client.status not in ("running", "connecting"):
                    raise WorkersLost(f"lost the Dask scheduler at {where} "
                                      f"(client {client.status})")
                threads = _dask_thread_count(client)
                if threads > 0:
                    no_workers_since = None
                elif no_workers_since is None:
                    no_workers_since = now
                    if stream is not None:
                        print(f"campaign: no Dask worker at {where}; waiting up to "
                              f"{worker_timeout_s:g} s for one", file=stream, flush=True)
                if no_workers_since is not None and \
                        now - max(no_workers_since, last_progress) >= worker_timeout_s:
                    raise WorkersLost(f"no Dask worker at {where} and no run finished for "
                                      f"{worker_timeout_s:g} s (--worker-timeout)")
            time.sleep(0.1)
    except BaseException:
        try:
            client.cancel(list(in_flight))
        except Exception:  # The scheduler may be gone.
            pass
        raise
