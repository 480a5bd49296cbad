"""Campaigns under faults and bad input (issue 15): a lost worker is a recorded row and the
campaign goes on, a lost Dask worker set stops it cleanly (exit 4), one campaign per folder, no
row ever dropped, and every bad flag refused (exit 2) before any run."""

import io
import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import pandas
import pytest

from auv_drake.campaigns import execution, spec as spec_module
from auv_drake.campaigns.execution import (
    KILL_WORKER_HOOK,
    WorkersLost,
    execute_run,
    run_campaign,
)
from auv_drake.campaigns.spec import (
    MAX_SEED,
    expand_campaign,
    parse_grid,
    parse_seeds,
    run_id_of,
    run_scenario_of,
)
from auv_drake.campaigns.store import (
    CampaignLock,
    ResultStore,
    is_infrastructure_failure,
    metrics_row,
    write_parquet,
)
from auv_drake.cli import EXIT_BAD_INPUT, EXIT_WORKERS_LOST
from auv_drake.cli import main as cli_main
from auv_drake.simulation.scenario import load_scenario

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def tiny_specs(count=4):
    """``count`` real runs of 0.05 s (about 0.4 s each once a worker has imported Drake)."""
    return expand_campaign(["paper-no-fault"], seeds=list(range(count)), duration=0.05)


def jsonl_rows(out):
    with open(os.path.join(out, "results.jsonl")) as handle:
        return [json.loads(line) for line in handle]


def forbid_runs(monkeypatch):
    def no_run(spec):
        raise AssertionError("a run started")
    monkeypatch.setattr(execution, "execute_run", no_run)
    monkeypatch.setattr(execution, "execute_item", no_run)  # a batch, or a run alone


# -- lost workers ------------------------------------------------------------------------------

def test_a_killed_pool_worker_is_one_lost_row_and_a_resume_redoes_only_it(tmp_path,
                                                                          monkeypatch):
    specs = tiny_specs(3)
    doomed = specs[1].run_id
    monkeypatch.setenv(KILL_WORKER_HOOK, doomed)
    out, progress = str(tmp_path / "sweep"), io.StringIO()
    rows = run_campaign(specs, out, workers=2, stream=progress)
    # Every run has a row; only the run whose worker died is lost (the run that shared the
    # broken pool with it was rerun alone and finished).
    status = {row["run_id"]: (row["status"], row.get("failure_kind")) for row in rows}
    assert status == {spec.run_id: ("ok", None) if spec.run_id != doomed
                      else ("failed", "infrastructure") for spec in specs}
    lost = next(row for row in rows if row["run_id"] == doomed)
    assert lost["message"].startswith("worker lost: ") and lost["run_wall_time_s"] is None
    assert is_infrastructure_failure(lost)
    # The progress line of the lost run (no wall time) is printed, not a TypeError.
    assert "worker lost" in progress.getvalue() and "(-; elapsed" in progress.getvalue()
    # A resume (hook off) redoes the lost run alone, without --retry-failed.
    monkeypatch.delenv(KILL_WORKER_HOOK)
    calls = []
    monkeypatch.setattr(execution, "execute_run", lambda spec: calls.append(spec["run_id"])
                        or execute_run(spec))
    again = run_campaign(specs, out, workers=0, stream=None)
    assert calls == [doomed]
    assert [row["status"] for row in again] == ["ok"] * 3


def test_failed_runs_are_kept_but_infrastructure_failures_are_redone(tmp_path):
    (spec,) = tiny_specs(1)
    run = metrics_row(spec.to_dict(), "failed", "ValueError: bad", {}) | {"failure_kind": "run"}
    lost = metrics_row(spec.to_dict(), "failed", "worker lost: x", {}) | {
        "failure_kind": "infrastructure"}
    old_format = metrics_row(spec.to_dict(), "failed", "worker failed: BrokenProcessPool: x", {})
    diverged = metrics_row(spec.to_dict(), "diverged", "diverged at t = 1", {})
    assert [is_infrastructure_failure(row) for row in (run, lost, old_format, diverged)] == \
        [False, True, True, False]
    store = ResultStore(str(tmp_path), stream=None)
    for row, done in ((run, True), (lost, False), (old_format, False), (diverged, True)):
        store.add(row)
        assert store.done(spec.run_id) is done


@pytest.mark.slow  # Each kill restarts a Dask worker (a fresh Drake import): about 30 s.
def test_dask_killed_worker_is_a_lost_row_and_the_campaign_goes_on(tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed")
    import dask

    specs = tiny_specs(3)
    monkeypatch.setenv(KILL_WORKER_HOOK, specs[0].run_id)
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}), \
            distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                     dashboard_address=None) as cluster:
        rows = run_campaign(specs, str(tmp_path), scheduler=cluster.scheduler_address,
                            stream=None, worker_timeout_s=60)
    assert [(row["status"], row.get("failure_kind")) for row in rows] == \
        [("failed", "infrastructure"), ("ok", None), ("ok", None)]
    assert "KilledWorker" in rows[0]["message"]


def test_losing_every_dask_worker_stops_cleanly_keeping_the_finished_rows(tmp_path):
    distributed = pytest.importorskip("distributed")
    specs = tiny_specs(12)
    out = str(tmp_path)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        def lose_the_workers(row):
            if cluster.workers:
                cluster.scale(0)
        start = time.monotonic()
        with pytest.raises(WorkersLost, match=r"no Dask worker .* for 2 s.*recorded"):
            # One run per task (batch size 1), so that rows come one at a time.
            run_campaign(specs, out, scheduler=cluster.scheduler_address, stream=None,
                         on_row=lose_the_workers, worker_timeout_s=2.0, batch_size=1)
        assert time.monotonic() - start < 60
    recorded = jsonl_rows(out)
    assert 1 <= len(recorded) < len(specs)
    table = pandas.read_csv(os.path.join(out, "results.csv"))
    assert sorted(table["run_id"]) == sorted(row["run_id"] for row in recorded)


def test_sweep_exits_4_when_the_cluster_has_no_worker(tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=0, processes=True,
                                  dashboard_address=None) as cluster:
        code = cli_main(["sweep", "paper", "--duration", "0.05", "--out", str(tmp_path),
                         "--scheduler", cluster.scheduler_address, "--worker-timeout", "1"])
    assert code == EXIT_WORKERS_LOST == 4
    assert "no Dask worker" in capsys.readouterr().err


@pytest.mark.parametrize("address, reason", [
    ("tcp://127.0.0.1:1", "cannot connect (Connection refused)"),
    ("127.0.0.1:1", "cannot connect (Connection refused)"),
    ("tcp://nosuchhost.invalid:8786", "cannot connect (unknown host 'nosuchhost.invalid'"),
    ("inproc://10.0.0.1/123/1", "an inproc:// address names a scheduler inside one Python "
                                "process, and this command starts none")])
def test_a_scheduler_the_command_cannot_reach_is_refused_at_once_with_exit_2(
        tmp_path, monkeypatch, capsys, address, reason):
    # A TCP connection is tried first: a refused port or an unknown host is said at once, not
    # after Dask's Client has retried until its timeout.
    forbid_runs(monkeypatch)
    code = cli_main(["sweep", "paper", "--out", str(tmp_path / "sweep"), "--scheduler",
                     address])
    error = capsys.readouterr().err
    assert code == EXIT_BAD_INPUT
    assert f"auv-drake: error: --scheduler {address}: {reason}" in error
    assert "Traceback" not in error and not (tmp_path / "sweep").exists()


def test_pool_workers_exit_when_the_campaign_process_is_killed(tmp_path):
    parent = subprocess.Popen([sys.executable, "-c", textwrap.dedent("""
        import os, sys, time
        from auv_drake.campaigns.execution import make_worker_pool
        pool = make_worker_pool(1)
        print(pool.submit(os.getpid).result(), flush=True)
        pool.submit(time.sleep, 120)
        time.sleep(120)
        """)], stdout=subprocess.PIPE, text=True, env=os.environ | {"PYTHONPATH": ROOT})
    try:
        worker = int(parent.stdout.readline())
        parent.send_signal(signal.SIGKILL)
        parent.wait(timeout=10)
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline and _alive(worker):
            time.sleep(0.2)
        assert not _alive(worker), "the orphaned pool worker is still running"
    finally:
        parent.kill()


def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as handle:
            return handle.read().split(")")[-1].split()[0] not in ("Z", "X")
    except FileNotFoundError:
        return False


# -- one folder, one campaign; no row dropped ----------------------------------------------------

def test_a_second_campaign_into_a_folder_in_use_is_refused(tmp_path, monkeypatch, capsys):
    forbid_runs(monkeypatch)
    out = str(tmp_path)
    with CampaignLock(out):
        code = cli_main(["sweep", "paper", "--duration", "0.05", "--workers", "0",
                         "--out", out])
    assert code == EXIT_BAD_INPUT
    error = capsys.readouterr().err
    assert "another campaign is running" in error and f"pid {os.getpid()}" in error
    # Released: the same folder can be used again.
    with CampaignLock(out):
        pass


def test_tables_are_rebuilt_from_every_row_of_results_jsonl(tmp_path):
    specs = tiny_specs(3)
    out = str(tmp_path)
    first = ResultStore(out, stream=None)
    second = ResultStore(out, stream=None)  # As an earlier, unlocked second sweep would.
    rows = [metrics_row(spec.to_dict(), "ok", "", {}) for spec in specs]
    first.add(rows[0])
    second.add(rows[1])
    first.add(rows[2])
    first.write_tables([specs[0].run_id])
    for name in ("results.csv", "results.parquet"):
        table = (pandas.read_csv if name.endswith("csv") else pandas.read_parquet)(
            os.path.join(out, name))
        assert list(table["run_id"]) == [spec.run_id for spec in specs]


def test_results_files_are_created_with_the_umask_modes(tmp_path):
    old = os.umask(0o022)
    try:
        out = str(tmp_path)
        run_campaign(tiny_specs(1), out, workers=0, stream=None)
    finally:
        os.umask(old)
    for name in ("results.jsonl", "results.csv", "results.parquet"):
        assert os.stat(os.path.join(out, name)).st_mode & 0o777 == 0o644, name


# -- bad input, refused before any run -------------------------------------------------------

def test_out_that_is_a_file_or_unwritable_is_refused_before_any_run(tmp_path, monkeypatch,
                                                                    capsys):
    forbid_runs(monkeypatch)
    target = tmp_path / "a_file"
    target.write_text("x")
    for command in ("sweep", "compare"):
        assert cli_main([command, "paper", "--workers", "0", "--out", str(target)]) == 2
        assert "is a file, not a folder" in capsys.readouterr().err
    assert cli_main(["sweep", "paper", "--workers", "0", "--out", "/proc/auv_drake_out"]) == 2
    assert "cannot be written" in capsys.readouterr().err
    if os.geteuid() == 0:
        pytest.skip("root writes anywhere")
    locked = tmp_path / "read_only"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        assert cli_main(["sweep", "paper", "--workers", "0", "--out", str(locked)]) == 2
        assert "cannot be written" in capsys.readouterr().err
        assert cli_main(["sweep", "paper", "--workers", "0",
                         "--out", str(locked / "sub")]) == 2
        assert "cannot be written" in capsys.readouterr().err
    finally:
        locked.chmod(0o700)


def test_damaged_results_jsonl_lines_are_skipped_with_a_warning_naming_them(tmp_path):
    specs = tiny_specs(3)
    good = [json.dumps(metrics_row(spec.to_dict(), "ok", "", {})) for spec in specs]
    (tmp_path / "results.jsonl").write_text("\n".join([
        good[0], '{"status": "ok", "seed": 1}', "[1, 2]", good[1][:30], good[1],
        '{"run_id": "abc"}', good[2][:25]]))
    warnings = io.StringIO()
    store = ResultStore(str(tmp_path), stream=warnings)
    assert list(store.rows) == [specs[0].run_id, specs[1].run_id]
    text = warnings.getvalue()
    for expected in ("line 2 has no run_id", "line 3 has no run_id", "line 4 is not JSON",
                     "line 6 (run abc) has no status", "line 7 is cut short"):
        assert expected in text
    # The cut line is removed, so the next record starts on its own line and is read back.
    store.add(json.loads(good[2]))
    assert list(ResultStore(str(tmp_path), stream=None).rows) == [s.run_id for s in specs]


def test_seeds_are_bounded_and_never_built_beyond_the_limit():
    start = time.monotonic()
    with pytest.raises(ValueError, match="1000000000 seeds; a campaign holds at most 1000000"):
        parse_seeds("0-999999999")
    assert time.monotonic() - start < 1.0  # Counted, not built.
    with pytest.raises(ValueError, match=r"seeds must be <= 4294967295 \(2\*\*32 - 1\)"):
        parse_seeds(str(2**64))
    assert parse_seeds(f"{MAX_SEED - 1}-{MAX_SEED}") == [MAX_SEED - 1, MAX_SEED]
    for empty in ("", "  "):
        with pytest.raises(ValueError, match="no seeds given"):
            parse_seeds(empty)
    with pytest.raises(ValueError, match="seed must be in 0..4294967295"):
        expand_campaign(["paper"], seeds=[2**32])
    # The run count is checked before any run is built: 3 x 2 x 200001 > 1e6.
    with pytest.raises(ValueError, match="1200006 runs .* at most 1000000"):
        expand_campaign(["paper"] * 3, seeds=range(200001), grid={"controller.k": [1, 2]})


def test_sweep_refuses_empty_seeds_and_a_seed_given_twice(tmp_path, monkeypatch, capsys):
    forbid_runs(monkeypatch)
    out = str(tmp_path)
    assert cli_main(["sweep", "paper", "--seeds", "", "--out", out]) == 2
    assert "no seeds given" in capsys.readouterr().err
    assert cli_main(["sweep", "paper", "--seeds", "5", "--set", "seed=1,2", "--out", out]) == 2
    assert "--seeds and --set seed=1,2 both set the seed" in capsys.readouterr().err
    assert cli_main(["sweep", "paper", "--seeds", str(2**64), "--out", out]) == 2
    assert not os.path.exists(os.path.join(out, "results.jsonl"))
    assert [name for name in os.listdir(out) if name.startswith(".tmp_")] == []


def test_a_repeated_set_key_is_refused_naming_both():
    with pytest.raises(ValueError, match=r"--set controller.k is given twice "
                                         r"\(controller.k=10,20 and --set controller.k=30\)"):
        parse_grid(["controller.k=10,20", "controller.k=30"])
    assert parse_grid(["controller.k=10,20", "seed=3"]) == {"controller.k": [10, 20],
                                                             "seed": [3]}


#: (case, --set flag, fragments of the message). Each is refused (exit 2) before any folder or run.
BAD_SET_VALUES = [
    ("unclosed list", "controller.Lambda=[1,2",
     ["--set controller.Lambda='[1,2'", "not valid YAML", "expected ',' or ']'"]),
    ("reversed brackets", "controller.Lambda=]1,2[", ["--set controller.Lambda=']1,2['",
                                                      "not valid YAML"]),
    ("python tag", 'controller.k=!!python/object/apply:os.system ["true"]',
     ["--set controller.k=", "'!!python/object/apply:os.system' is not allowed"]),
    ("undefined alias", "description=*a", ["--set description='*a'", "undefined alias 'a'"]),
    ("text after a block scalar", "description=|\n  x\nseed: 7",
     ["--set description=", "more than one YAML value", "line 3", "'seed'"]),
    ("a mapping", "description=a: b", ["--set description='a: b'", "not one YAML value"]),
    ("YAML 1.1 number", "controller.k=1_0", ["--set controller.k='1_0'", "write 10"]),
    ("a 400-digit integer", "controller.k=1" + "0" * 400, ["--set controller.k=",
                                                           "401 characters"]),
    ("a 4400-digit integer", "vehicle.mass=" + "1" * 4400, ["--set vehicle.mass=",
                                                            "4400 characters"]),
]


@pytest.mark.parametrize("case,flag,fragments", BAD_SET_VALUES,
                         ids=[case for case, _, _ in BAD_SET_VALUES])
def test_a_bad_set_value_exits_2_naming_it_before_any_work(tmp_path, capsys, monkeypatch, case,
                                                           flag, fragments):
    forbid_runs(monkeypatch)
    out = tmp_path / "sweep"
    assert cli_main(["sweep", "paper", "--seeds", "0", "--duration", "1", "--workers", "0",
                     "--set", flag, "--out", str(out)]) == EXIT_BAD_INPUT
    error = capsys.readouterr().err
    assert "Traceback" not in error and error.count("\n") == 1, error
    for fragment in fragments:
        assert fragment in error, error
    assert not out.exists()


@pytest.mark.parametrize("flags, fragment", [
    (["--seeds", "1_0"], "--seeds '1_0': expected integers"),
    (["--duration", "1_0"], "--duration: not a number: '1_0'"),
    (["--workers", "1_0"], "--workers: not an integer: '1_0'"),
    (["--worker-timeout", " 5"], "--worker-timeout: not a number: ' 5'"),
    (["--batch-size", "1_0"], "--batch-size must be an integer >= 1 (1: no batching) or 'auto', "
                              "got '1_0'"),
])
def test_a_number_option_takes_only_a_plain_number(tmp_path, capsys, monkeypatch, flags,
                                                  fragment):
    forbid_runs(monkeypatch)
    out = tmp_path / "sweep"
    try:
        code = cli_main(["sweep", "paper", *flags, "--out", str(out)])
    except SystemExit as exit_info:   # argparse's own exit
        code = exit_info.code
    assert code == EXIT_BAD_INPUT
    assert fragment in capsys.readouterr().err
    assert not out.exists()


def test_set_values_still_read_as_yaml():
    assert parse_grid(["controller.Lambda=[5, 5, 5],[4,4,4]", "description='a: b',\"1_0\"",
                       "controller.k=&x 30"]) == {
        "controller.Lambda": [[5, 5, 5], [4, 4, 4]], "description": ["a: b", "1_0"],
        "controller.k": [30]}


def test_a_seed_grid_alone_labels_and_runs_each_seed():
    specs = expand_campaign(["paper"], grid={"seed": [1, 2]}, duration=1.0)
    assert [(spec.seed, spec.overrides) for spec in specs] == [(1, {"seed": 1}),
                                                              (2, {"seed": 2})]
    assert [run_scenario_of(spec.to_dict()).seed for spec in specs] == [1, 2]
    assert [spec.settings for spec in specs] == [(("duration", 1.0), ("seed", 1)),
                                                (("duration", 1.0), ("seed", 2))]


def test_each_run_gets_the_scenario_of_setting_it_up_alone(monkeypatch):
    stream = io.StringIO()
    monkeypatch.setattr(spec_module, "EXPANSION_PROGRESS_PERIOD_S", 0.0)
    specs = expand_campaign(["paper"], seeds=[0, 7, MAX_SEED],
                            grid={"controller.k": [20, 40]}, stream=stream)
    assert len(specs) == 6
    for spec in specs:
        alone = load_scenario("paper")
        alone.controller.k = float(spec.overrides["controller.k"])
        alone.seed = spec.seed
        assert run_scenario_of(spec.to_dict()).to_yaml() == alone.to_yaml()
        assert spec.run_id == run_id_of(alone, spec.seed)
    assert "campaign: expanding, 6 of 6 runs built" in stream.getvalue()


def test_parquet_failure_leaves_no_temporary_file_and_no_stale_table(tmp_path):
    path = str(tmp_path / "results.parquet")
    with pytest.raises(OverflowError):
        write_parquet([{"run_id": "a", "big": 2**64}], path)
    assert os.listdir(tmp_path) == []
    (spec,) = tiny_specs(1)
    warnings = io.StringIO()
    store = ResultStore(str(tmp_path), stream=warnings)
    store.add(metrics_row(spec.to_dict(), "ok", "", {}) | {"big": 1})
    store.write_tables()
    assert os.path.exists(path)
    store.add(metrics_row(spec.to_dict(), "ok", "", {}) | {"run_id": "b", "big": 2**64})
    store.write_tables()
    assert not os.path.exists(path) and "results.parquet not written" in warnings.getvalue()
    assert len(pandas.read_csv(str(tmp_path / "results.csv"))) == 2
    assert [name for name in os.listdir(tmp_path) if name.startswith(".tmp_")] == []


def test_rows_carry_the_health_verdict_when_the_run_has_one():
    (spec,) = tiny_specs(1)
    row = metrics_row(spec.to_dict(), "ok", "", {
        "health": "degraded", "health_reasons": ["thrusters saturated 100 % of the time",
                                                 "tracking error 0.26 m > 0.1 m"]})
    assert row["health"] == "degraded"
    assert row["health_reasons"] == ("thrusters saturated 100 % of the time; "
                                     "tracking error 0.26 m > 0.1 m")
    assert "health" not in metrics_row(spec.to_dict(), "ok", "", {})


def test_losing_the_dask_scheduler_stops_cleanly_keeping_the_finished_rows(tmp_path):
    distributed = pytest.importorskip("distributed")
    specs = tiny_specs(12)
    out = str(tmp_path)
    cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                       dashboard_address=None)
    try:
        def lose_the_scheduler(row):
            if cluster.status.name == "running":
                cluster.close()
        start = time.monotonic()
        with pytest.raises(WorkersLost,
                           match=r"(lost the Dask scheduler|no Dask worker).*recorded"):
            # One run per task (batch size 1), so that rows come one at a time.
            run_campaign(specs, out, scheduler=cluster.scheduler_address, stream=None,
                         on_row=lose_the_scheduler, worker_timeout_s=5.0, batch_size=1)
        assert time.monotonic() - start < 60
    finally:
        cluster.close()
    recorded = jsonl_rows(out)
    assert 1 <= len(recorded) < len(specs)
    assert all(row["status"] == "ok" for row in recorded)
    assert len(pandas.read_csv(os.path.join(out, "results.csv"))) == len(recorded)


@pytest.mark.parametrize("command", [
    ["sweep", "paper", "--seeds", "0", "--duration", "1", "--workers", "0",
     "--set", "a.b.c.d=1"],
    ["sweep", "paper", "--seeds", "0", "--duration", "1", "--workers", "0",
     "--set", "controller.k=-1"],
    ["sweep", "no-such-scenario", "--seeds", "0", "--workers", "0"],
    ["compare", "no-such-scenario", "--duration", "1", "--workers", "0"],
], ids=["unknown key", "bad value", "sweep unknown scenario", "compare unknown scenario"])
def test_a_refused_campaign_leaves_no_folder_behind(tmp_path, capsys, command):
    from auv_drake.cli import main

    out = tmp_path / "campaign"
    assert main(command + ["--out", str(out)]) == 2
    assert "error" in capsys.readouterr().err
    assert not out.exists()
    out.mkdir()  # A folder that was there before stays, empty or not.
    assert main(command + ["--out", str(out)]) == 2
    assert out.is_dir()


def test_a_campaigns_lines_go_to_the_stderr_of_the_moment_and_none_is_silent(tmp_path, capsys):
    # The default stream is the sys.stderr current when a line is written (here pytest's
    # capture, made after the modules were imported); stream=None prints nothing.
    run_campaign(tiny_specs(1), str(tmp_path / "default"), workers=0)
    assert "[1/1]" in capsys.readouterr().err
    run_campaign(tiny_specs(1), str(tmp_path / "silent"), workers=0, stream=None)
    assert capsys.readouterr().err == ""
