"""Every shipped scenario in one batched campaign (issue 14's acceptance): no preset is refused
by the batch runner, and each run's row from a batch equals its row run alone (1 % relative or
1e-6 absolute; a diverged run by its time and signal), in one campaign that mixes them all."""

import dataclasses
import glob
import os

import numpy as np
import pytest

from auv_drake.campaigns import batching
from auv_drake.campaigns.execution import run_campaign
from auv_drake.campaigns.spec import expand_campaign
from auv_drake.simulation.batch import batch_refusal, simulate_batch
from auv_drake.simulation.metrics import tracking_metrics
from auv_drake.simulation.run import run_scenario
from auv_drake.simulation.scenario import load_scenario
from test_campaign_batching import assert_like_single_runs, count_calls

PRESETS = sorted(glob.glob(os.path.join("diagrams", "scenarios", "*.yaml")))


@pytest.mark.parametrize("path", PRESETS, ids=os.path.basename)
def test_no_shipped_scenario_is_refused_by_the_batch_runner(path):
    assert batch_refusal(load_scenario(path)) is None


@pytest.mark.slow
def test_every_shipped_scenario_mixed_in_one_batched_campaign_matches_its_single_runs(
        tmp_path, monkeypatch):
    monkeypatch.setattr(batching, "MIN_AUTOMATIC_BATCH_SIZE", 2)  # two seeds a preset batch
    # 2 s: past the slowest preset's first fixes (10 Hz, 0.1 s latency) and the EKF's start-up;
    # two seeds each, so every structure forms a batch of at least two vehicles.
    specs = expand_campaign(PRESETS, seeds=[0, 1], duration=2.0)
    single = {row["run_id"]: row for row in
              run_campaign(specs, str(tmp_path / "single"), workers=0, stream=None,
                           batch_size=1)}
    calls = count_calls(monkeypatch)
    batched = run_campaign(specs, str(tmp_path / "batched"), workers=0, stream=None)
    assert calls["single"] == [], "a run was left out of the batches"
    assert sorted(len(batch) for batch in calls["batch"]) and all(
        len(batch) >= 2 for batch in calls["batch"])
    assert [row["run_id"] for row in batched] == [spec.run_id for spec in specs]
    assert {row["status"] for row in batched} == {row["status"] for row in single.values()}
    assert_like_single_runs(batched, single)


def test_a_structure_refusal_names_the_field_that_differs():
    first = load_scenario(os.path.join("diagrams", "scenarios", "noisy_sensors.yaml"))
    other = load_scenario(os.path.join("diagrams", "scenarios", "noisy_sensors.yaml"))
    other.pose_sensors.position.noise_std = [0.002, 0.002]
    with pytest.raises(ValueError, match=r"scenario 1 .*its pose_sensors\.position\.noise_std "
                                         r"differs"):
        simulate_batch([first, other])


def test_a_batch_log_has_the_ekf_loss_estimate_the_single_log_has():
    scenario = dataclasses.replace(
        load_scenario(os.path.join("diagrams", "scenarios", "acoustic_10hz.yaml")), duration=0.5)
    single = run_scenario(scenario)
    [result] = simulate_batch([scenario], keep_logs=True)
    assert "effectiveness_estimate" in single.log and "effectiveness_estimate" in result.log
    np.testing.assert_allclose(result.log["effectiveness_estimate"],
                               single.log["effectiveness_estimate"], rtol=1e-6, atol=1e-9)
    assert "effectiveness_mean_abs_error" in tracking_metrics(result.log)
