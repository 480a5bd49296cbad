"""Stopping ``auv-drake`` from outside (auv_drake.stopping, auv_drake.cli,
auv_drake.campaigns.execution): Ctrl-C (once or twice) and SIGTERM to a sweep's process group
keep tables that hold exactly the rows of results.jsonl, with one line and no traceback; a long
batch stops at once; a reader that goes away does not stop a sweep; a lost or malformed Dask
scheduler is one clear line; a run's folder is no campaign's; a run keeps its files through a
second Ctrl-C."""

import json
import os
import signal
import subprocess
import sys
import time

import pandas
import pytest

from auv_drake.campaigns import execution
from auv_drake.campaigns.execution import check_scheduler_address
from auv_drake.cli import EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_WORKERS_LOST
from auv_drake.cli import main as cli_main

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: A command stopped by SIGTERM (128 + 15).
EXIT_TERMINATED = 143


def _start(argv, **options):
    """``python -m auv_drake.cli ARGV`` in a session (process group) of its own, with SIGINT and
    SIGTERM at their defaults (a test run as a background job inherits them ignored)."""
    def reset():
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
    options.setdefault("stdout", subprocess.PIPE)
    options.setdefault("stderr", subprocess.PIPE)
    return subprocess.Popen([sys.executable, "-m", "auv_drake.cli", *argv], cwd=ROOT,
                            env=dict(os.environ, PYTHONPATH=ROOT), text=True,
                            start_new_session=True, preexec_fn=reset, **options)


def _jsonl_ids(out):
    path = os.path.join(out, "results.jsonl")
    if not os.path.exists(path):
        return []
    with open(path) as handle:
        return [json.loads(line)["run_id"] for line in handle if line.endswith("\n")]


def _wait_for_rows(process, out, count, limit_s=120.0):
    deadline = time.monotonic() + limit_s
    while len(_jsonl_ids(out)) < count:
        assert process.poll() is None, process.communicate()[1]
        assert time.monotonic() < deadline, f"fewer than {count} rows after {limit_s:g} s"
        time.sleep(0.02)


def _wait_for_busy_worker(process, cpu_s, limit_s=120.0):
    """Until ``process`` has a spawned pool worker (a child running multiprocessing's
    spawn_main) that has used ``cpu_s`` seconds of processor time."""
    tick = os.sysconf("SC_CLK_TCK")
    deadline = time.monotonic() + limit_s
    while True:
        assert process.poll() is None, process.communicate()[1]
        assert time.monotonic() < deadline, f"no busy pool worker after {limit_s:g} s"
        children = []
        for task in os.listdir(f"/proc/{process.pid}/task"):
            with open(f"/proc/{process.pid}/task/{task}/children") as handle:
                children += handle.read().split()
        for child in children:
            try:
                with open(f"/proc/{child}/cmdline", "rb") as handle:
                    if b"spawn_main" not in handle.read():
                        continue
                with open(f"/proc/{child}/stat") as handle:
                    fields = handle.read().rsplit(")", 1)[1].split()
                if (int(fields[11]) + int(fields[12])) / tick >= cpu_s:  # utime + stime
                    return
            except FileNotFoundError:
                pass
        time.sleep(0.05)


def _signal_group(process, number, times=1, gap_s=0.02):
    for index in range(times):
        if index:
            time.sleep(gap_s)
        os.killpg(process.pid, number)


def _finish(process, limit_s=60.0):
    try:
        _, error = process.communicate(timeout=limit_s)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.communicate()
    return error


def _assert_tables_hold_the_jsonl_rows(out):
    recorded = _jsonl_ids(out)
    assert sorted(pandas.read_csv(os.path.join(out, "results.csv"))["run_id"]) \
        == sorted(recorded)
    assert sorted(pandas.read_parquet(os.path.join(out, "results.parquet"))["run_id"]) \
        == sorted(recorded)
    return recorded


def _assert_one_clean_last_line(error, text):
    assert "Traceback" not in error and "Exception ignored" not in error, error
    assert "leaked" not in error, error
    assert text in error.strip().splitlines()[-1], error


@pytest.mark.slow
def test_two_ctrl_c_keep_tables_of_exactly_the_recorded_rows(tmp_path):
    out = str(tmp_path / "sweep")
    process = _start(["sweep", "paper", "--seeds", "0-15", "--duration", "1", "--workers", "2",
                      "--batch-size", "1", "--out", out])
    _wait_for_rows(process, out, 4)
    _signal_group(process, signal.SIGINT, times=2)
    error = _finish(process)
    assert process.returncode == EXIT_INTERRUPTED, error
    recorded = _assert_tables_hold_the_jsonl_rows(out)
    assert 4 <= len(recorded) < 16
    _assert_one_clean_last_line(error, f"interrupted: {len(recorded)} of 16 runs recorded")


@pytest.mark.slow
def test_ctrl_c_between_batches_leaves_every_table_and_no_worker_traceback(tmp_path):
    out = str(tmp_path / "sweep")
    process = _start(["sweep", "paper", "--seeds", "0-23", "--duration", "2", "--workers", "2",
                      "--batch-size", "8", "--out", out])
    _wait_for_rows(process, out, 8)
    _signal_group(process, signal.SIGINT, times=2)
    error = _finish(process)
    assert process.returncode == EXIT_INTERRUPTED, error
    assert len(_assert_tables_hold_the_jsonl_rows(out)) in (8, 16)
    _assert_one_clean_last_line(error, "runs recorded")


@pytest.mark.slow
def test_ctrl_c_stops_a_long_batch_at_once_saying_its_runs_were_not_recorded(tmp_path):
    # One batch of 16 runs of 1000 s: minutes of simulation, which the Ctrl-C must not wait for.
    out = str(tmp_path / "sweep")
    process = _start(["sweep", "paper", "--seeds", "0-15", "--duration", "1000", "--workers",
                      "1", "--batch-size", "16", "--out", out])
    _wait_for_busy_worker(process, cpu_s=1.0)  # Importing Drake to run the batch.
    process.send_signal(signal.SIGINT)  # `kill -INT PID`: to the campaign process alone.
    error = _finish(process, limit_s=60.0)
    assert process.returncode == EXIT_INTERRUPTED, error
    assert _jsonl_ids(out) == []
    _assert_one_clean_last_line(error, "interrupted: 0 of 16 runs recorded")
    assert "the 16 runs in flight were stopped and not recorded" in error


@pytest.mark.slow
def test_sigterm_stops_a_sweep_as_ctrl_c_does_with_exit_143(tmp_path):
    out = str(tmp_path / "sweep")
    process = _start(["sweep", "paper", "--seeds", "0-15", "--duration", "1", "--workers", "2",
                      "--batch-size", "1", "--out", out])
    _wait_for_rows(process, out, 3)
    _signal_group(process, signal.SIGTERM)
    error = _finish(process)
    assert process.returncode == EXIT_TERMINATED, error
    recorded = _assert_tables_hold_the_jsonl_rows(out)
    _assert_one_clean_last_line(error, f"terminated (SIGTERM): {len(recorded)} of 16 runs")


@pytest.mark.slow
def test_a_reader_that_goes_away_does_not_stop_the_sweep(tmp_path):
    # `auv-drake sweep ... 2>&1 | head -3`: the progress lines' reader is gone after 3 lines.
    out = str(tmp_path / "sweep")
    process = _start(["sweep", "paper", "--seeds", "0-7", "--duration", "0.5", "--workers", "2",
                      "--batch-size", "1", "--out", out], stderr=subprocess.STDOUT)
    for _ in range(3):
        process.stdout.readline()
    process.stdout.close()
    assert process.wait(timeout=120) == 0
    assert len(_assert_tables_hold_the_jsonl_rows(out)) == 8


@pytest.mark.slow
def test_losing_the_scheduler_is_one_line_without_distributed_tracebacks(tmp_path):
    pytest.importorskip("distributed")
    cluster = subprocess.Popen([sys.executable, "-c", (
        "import time, distributed\n"
        "cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,"
        " dashboard_address=None)\n"
        "print(cluster.scheduler_address, flush=True)\n"
        "time.sleep(600)\n")], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
        start_new_session=True)
    try:
        address = cluster.stdout.readline().strip()
        out = str(tmp_path / "sweep")
        process = _start(["sweep", "paper", "--seeds", "0-31", "--duration", "1",
                          "--batch-size", "1", "--scheduler", address, "--out", out])
        _wait_for_rows(process, out, 2)
        os.killpg(cluster.pid, signal.SIGKILL)
        error = _finish(process, limit_s=120.0)
    finally:
        if cluster.poll() is None:
            os.killpg(cluster.pid, signal.SIGKILL)
        cluster.wait()
    assert process.returncode == EXIT_WORKERS_LOST, error
    assert "distributed" not in error and "Traceback" not in error, error
    assert f"lost the Dask scheduler at {address}" in error.strip().splitlines()[-1]


@pytest.mark.parametrize("address, problem", [
    ("not a url", "holds white space"),
    ("tcp://127.0.0.1", "no HOST:PORT"),
    ("http://127.0.0.1:8786", "unknown scheme 'http'"),
    ("127.0.0.1:port", "port 'port' is not a number"),
    ("tcp://127.0.0.1:70000", "port '70000' is not a number in 1..65535"),
    ("tcp://host:8786/path", "no HOST:PORT"),
])
def test_a_scheduler_address_of_the_wrong_form_is_refused_before_connecting(
        tmp_path, monkeypatch, capsys, address, problem):
    distributed = pytest.importorskip("distributed")

    def no_client(*args, **kwargs):
        raise AssertionError("a connection was tried")
    monkeypatch.setattr(distributed, "Client", no_client)
    monkeypatch.setattr(execution, "execute_item", no_client)
    code = cli_main(["sweep", "paper", "--out", str(tmp_path / "sweep"), "--scheduler",
                     address])
    error = capsys.readouterr().err
    assert code == EXIT_BAD_INPUT, error
    assert f"--scheduler {address!r}: {problem}" in error
    assert not (tmp_path / "sweep").exists()


@pytest.mark.parametrize("address", ["tcp://127.0.0.1:8786", "127.0.0.1:8786", "tls://h:1",
                                     "tcp://[::1]:8786", "ws://scheduler.example:80",
                                     "inproc://10.0.0.1/123/1"])
def test_the_usual_scheduler_addresses_pass_the_check(address):
    assert check_scheduler_address(address) == address


def test_a_failed_connection_leaves_no_traceback_at_exit(tmp_path):
    pytest.importorskip("distributed")
    # TLS without a TLS configuration: Client fails at once, after its event loop started.
    process = _start(["sweep", "paper", "--out", str(tmp_path / "sweep"), "--scheduler",
                      "tls://127.0.0.1:1"])
    error = _finish(process)
    assert process.returncode == EXIT_BAD_INPUT, error
    assert "Traceback" not in error and "Exception ignored" not in error, error
    assert error.strip().splitlines()[-1].startswith(
        "auv-drake: error: --scheduler tls://127.0.0.1:1: cannot connect")


def test_sweep_refuses_a_single_runs_folder_as_out(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(execution, "execute_item", lambda item: pytest.fail("a run started"))
    run = tmp_path / "run"
    run.mkdir()
    (run / "metrics.json").write_text("{}\n")
    (run / "scenario.yaml").write_text("name: paper\n")
    code = cli_main(["sweep", "paper", "--duration", "0.05", "--workers", "0", "--out",
                     str(run)])
    error = capsys.readouterr().err
    assert code == EXIT_BAD_INPUT
    assert f"--out {run}: holds a single run's results (metrics.json, scenario.yaml)" in error
    assert sorted(os.listdir(run)) == ["metrics.json", "scenario.yaml"]


def test_sweep_refuses_a_folder_of_other_files_as_out_and_resumes_a_campaigns(
        tmp_path, monkeypatch, capsys):
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "plan.txt").write_text("my notes\n")
    (notes / ".hidden").write_text("")
    monkeypatch.setattr(execution, "execute_item", lambda item: pytest.fail("a run started"))
    for command in ("sweep", "compare"):
        code = cli_main([command, "paper", "--duration", "0.05", "--workers", "0", "--out",
                         str(notes)])
        assert code == EXIT_BAD_INPUT
        assert (f"--out {notes}: holds files that are not a campaign's (plan.txt); choose an "
                "empty folder or a campaign's folder") in capsys.readouterr().err
    assert sorted(os.listdir(notes)) == [".hidden", "plan.txt"]
    monkeypatch.undo()
    # A campaign's folder, with the user's own files beside it, is resumed.
    campaign = tmp_path / "campaign"
    assert cli_main(["sweep", "paper", "--duration", "0.05", "--workers", "0", "--out",
                     str(campaign)]) == 0
    (campaign / "plan.txt").write_text("my notes\n")
    assert cli_main(["sweep", "paper", "--duration", "0.05", "--workers", "0", "--out",
                     str(campaign)]) == 0
    assert "1 already done" in capsys.readouterr().err


@pytest.mark.slow
def test_a_second_ctrl_c_while_a_run_is_written_loses_nothing(tmp_path):
    out = tmp_path / "run"
    process = _start(["run", "paper", "--out", str(out)])
    for line in process.stderr:  # The first progress line: t = 5 s of 60 simulated.
        if line.strip().startswith("t ="):
            break
    _signal_group(process, signal.SIGINT, times=2, gap_s=0.3)
    error = _finish(process, limit_s=120.0)
    assert process.returncode == EXIT_INTERRUPTED, error
    assert "Traceback" not in error, error
    assert error.strip().splitlines()[-1].startswith("health of the ")
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "interrupted" and "artifact_errors" not in metrics
    names = set(os.listdir(out))
    assert {"log.npz", "scenario.yaml", "fig2_path.png", "fig3_thrust.png", "fig4_errors.png",
            "fig5_velocity.png", "playback.html"} <= names


def test_ctrl_c_while_a_finished_run_is_written_waits_for_its_files(tmp_path, monkeypatch,
                                                                    capsys):
    from auv_drake.reporting import run_folder as run_module

    write_run = run_module.write_run

    def interrupted_while_writing(result, out_dir, **options):
        os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C as the first file is written.
        return write_run(result, out_dir, **options)
    monkeypatch.setattr(run_module, "write_run", interrupted_while_writing)
    scenario = tmp_path / "short.yaml"
    scenario.write_text("name: short\nduration: 0.5\n")
    out = tmp_path / "run"
    before = signal.getsignal(signal.SIGINT)
    try:
        code = cli_main(["run", str(scenario), "--out", str(out), "--quiet", "--no-playback"])
    finally:
        signal.signal(signal.SIGINT, before)  # The command leaves it ignored, as it exits.
    error = capsys.readouterr().err
    assert code == EXIT_INTERRUPTED
    assert error.strip().splitlines()[-1] == (
        f"auv-drake: interrupted while the results were written; every one is in {out}")
    assert json.loads((out / "metrics.json").read_text())["status"] == "ok"
    assert (out / "fig4_errors.png").stat().st_size > 0


@pytest.fixture
def signal_handlers():
    """The process's SIGINT and SIGTERM handlers, restored after the test (an interrupted
    command leaves both ignored, as a process that is stopping)."""
    saved = {number: signal.getsignal(number) for number in (signal.SIGINT, signal.SIGTERM)}
    for number in saved:
        signal.signal(number, signal.default_int_handler if number == signal.SIGINT
                      else signal.SIG_DFL)
    yield
    for number, handler in saved.items():
        signal.signal(number, handler)


def _swallow_a_ctrl_c():
    """A Ctrl-C whose KeyboardInterrupt is lost, as when it lands in an import's callback."""
    try:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.5)  # The handler runs at the next bytecode boundary.
    except KeyboardInterrupt:
        pass


def test_a_ctrl_c_lost_at_start_up_stops_the_campaign_at_its_next_row(tmp_path, monkeypatch,
                                                                      capsys, signal_handlers):
    from auv_drake import cli

    real_sweep = cli._cmd_sweep

    def sweep_after_a_lost_ctrl_c(args):
        _swallow_a_ctrl_c()
        return real_sweep(args)

    monkeypatch.setattr(cli, "_cmd_sweep", sweep_after_a_lost_ctrl_c)
    out = tmp_path / "campaign"
    status = cli_main(["sweep", "paper", "--seeds", "0-2", "--duration", "0.2", "--workers", "0",
                       "--batch-size", "1", "--out", str(out)])
    assert status == EXIT_INTERRUPTED
    rows = (out / "results.jsonl").read_text().splitlines()
    assert len(rows) == 1
    assert len(pandas.read_parquet(out / "results.parquet")) == 1
    message = capsys.readouterr().err
    assert "interrupted: 1 of 3 runs recorded" in message and "in flight" not in message


def test_a_ctrl_c_turned_into_a_library_error_at_start_up_is_a_stop(monkeypatch, capsys,
                                                                   signal_handlers):
    from auv_drake import cli

    def scenarios_failing_after_a_ctrl_c(args):
        _swallow_a_ctrl_c()
        raise RuntimeError("Could not initialize pydrake: KeyboardInterrupt")

    monkeypatch.setattr(cli, "_cmd_scenarios", scenarios_failing_after_a_ctrl_c)
    assert cli_main(["scenarios"]) == EXIT_INTERRUPTED
    error = capsys.readouterr().err.strip().splitlines()
    assert error == ["auv-drake: interrupted (RuntimeError: Could not initialize pydrake: "
                     "KeyboardInterrupt, raised where the signal landed)"]
