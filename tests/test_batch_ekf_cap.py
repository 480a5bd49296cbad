"""The batch EKF's history cap (issue 14): a batch of more EKF vehicles than the cap allows is
refused by check_batch, naming scenario 0, N, the per-vehicle rows and the largest N, before any
block is built; the shipped EKF presets allow the campaigns' automatic batch size; a campaign
cuts its batches (automatic or --batch-size) to the cap instead of failing a batch."""

import dataclasses
import os

import pytest

from auv_drake.blocks.ekf import MAX_BATCH_HISTORY_FLOATS, history_floats, max_batch_size
from auv_drake.campaigns import batching
from auv_drake.campaigns.batching import MAX_AUTOMATIC_BATCH_SIZE, group_runs, plan_batches
from auv_drake.campaigns.spec import expand_campaign
from auv_drake.simulation import diagram as diagram_module
from auv_drake.simulation.batch import batch_size_limit, build_batch, check_batch
from auv_drake.simulation.scenario import load_scenario

SCENARIOS = os.path.join(os.path.dirname(__file__), "..", "diagrams", "scenarios")


def long_history(name="acoustic_10hz", history_length=20.0):
    """A shipped EKF preset with a long history: a cap of a few dozen vehicles."""
    scenario = load_scenario(os.path.join(SCENARIOS, f"{name}.yaml"))
    return dataclasses.replace(scenario, ekf=dataclasses.replace(
        scenario.ekf, history_length=history_length))


def test_check_batch_refuses_more_vehicles_than_the_cap_before_any_block_is_built(monkeypatch):
    scenario = long_history()
    limit = batch_size_limit(scenario)
    rows = scenario.ekf.history_capacity()
    assert rows == 2001 and limit == MAX_BATCH_HISTORY_FLOATS // (rows * 245) == 34

    def no_block(*args, **kwargs):
        raise AssertionError("a block was built")

    for name in ("OdinPlant", "ExtendedKalmanFilter"):
        monkeypatch.setattr(diagram_module, name, no_block)  # build_loop's
    scenarios = [dataclasses.replace(scenario, seed=seed) for seed in range(limit + 1)]
    with pytest.raises(ValueError) as error:
        build_batch(scenarios)
    message = str(error.value)
    assert message.startswith(f"simulate_batch: scenario 0 ({scenario.name}): a batch of "
                              f"{limit + 1} vehicles")
    for part in (f"{rows} rows", f"at most {limit}", "ekf.history_length 20 s"):
        assert part in message, message
    check_batch(scenarios[:limit])  # at the cap: accepted


def test_the_shipped_ekf_presets_allow_the_automatic_batch_size():
    for name, expected in (("acoustic_10hz", 1342), ("tank_mocap", 2401)):
        scenario = load_scenario(os.path.join(SCENARIOS, f"{name}.yaml"))
        assert batch_size_limit(scenario) == max_batch_size(scenario.ekf) == expected
        assert expected >= MAX_AUTOMATIC_BATCH_SIZE
        assert expected * history_floats(scenario.ekf) <= MAX_BATCH_HISTORY_FLOATS
    paper = load_scenario(os.path.join(SCENARIOS, "paper.yaml"))
    assert paper.observer_kind != "ekf" and batch_size_limit(paper) is None


def test_group_runs_cuts_batches_to_the_keys_limit(monkeypatch):
    monkeypatch.setattr(batching, "MIN_AUTOMATIC_BATCH_SIZE", 1)  # groups of 10 batch too
    keys = [("a",)] * 10 + [("b",)] * 10
    limits = {("a",): 3}
    for batch_size in (None, 8):
        items = group_runs(keys, 2, batch_size=batch_size, limits=limits)
        assert sorted(i for item in items for i in item) == list(range(20))
        assert max(len(item) for item in items if item[0] < 10) <= 3
        assert max(len(item) for item in items if item[0] >= 10) == (5 if batch_size is None
                                                                       else 8)
    assert group_runs(keys, 2, batch_size=1, limits=limits) == [[i] for i in range(20)]


def test_a_campaign_batch_size_above_the_cap_is_cut_to_it():
    specs = expand_campaign([os.path.join(SCENARIOS, "acoustic_10hz.yaml")],
                            seeds=list(range(40)), grid={"ekf.history_length": [20.0]},
                            duration=1.0)
    plan = plan_batches(specs, slots=2, batch_size=40)
    assert sorted(len(item) for item in plan.items) == [6, 34]
    automatic = plan_batches(specs, slots=2)
    assert sorted(len(item) for item in automatic.items) == [20, 20]
