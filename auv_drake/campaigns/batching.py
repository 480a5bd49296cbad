"""How a campaign's runs are grouped into batches: :func:`plan_batches` groups the
runs whose scenarios share a structure (equal ``simulation.batch.batch_key``) and cuts each group
into batches, of the automatic size (:func:`automatic_batch_sizes`) or of a given ``--batch-size``
(:func:`parse_batch_size`; 1: every run alone). A run whose scenario
``simulation.batch.batch_refusal`` refuses runs alone, and :meth:`BatchPlan.describe` says how
many and why. ``execution`` runs the plan.
"""

import dataclasses
import math
from typing import Dict, Hashable, List, Optional, Sequence

from auv_drake.campaigns.spec import RunSpec, run_scenarios
from auv_drake.model.validation import check_integer
from auv_drake.model.yaml_check import is_integer_text

#: The largest batch the automatic rule forms: a batch's memory, and the work that a Ctrl-C or a
#: lost worker throws away (a batch's rows come when the whole batch ends), grow with it.
MAX_AUTOMATIC_BATCH_SIZE = 200
#: The smallest batch the automatic rule forms: below it the runs run one at a time, which is
#: faster. A batch's fixed cost per step is several times a traced single run's, so a small batch
#: loses: one batch of N against N single runs in one process, 4 s runs (2 cores,
#: loaded machine), paper 0.64 at N = 4 and 1.15 at 8; acoustic_10hz 0.97 at 4 and 2.6 at 8;
#: noisy_sensors 0.83 at 8 and 1.24 at 16 (its observer steps ten times as often).
MIN_AUTOMATIC_BATCH_SIZE = 8
#: The largest ``--batch-size`` accepted.
MAX_BATCH_SIZE = 100_000


def parse_batch_size(value, name: str = "--batch-size") -> Optional[int]:
    """A batch size as given on the command line: None or "auto" is the automatic size (None);
    otherwise an integer in 1..MAX_BATCH_SIZE (1: no batching). ValueError naming ``name``."""
    if value is None:
        return None
    if isinstance(value, str):
        text = value.strip()
        if text.lower() == "auto":
            return None
        if not is_integer_text(text):
            raise ValueError(f"{name} must be an integer >= 1 (1: no batching) or 'auto', got "
                             f"{value!r}")
        value = int(text)
    return check_integer(name, value, 1, MAX_BATCH_SIZE)


def automatic_batch_sizes(count: int, slots: int, cap: int = MAX_AUTOMATIC_BATCH_SIZE,
                          minimum: Optional[int] = None) -> List[int]:
    """The automatic rule: how ``count`` runs that can share a batch are split for ``slots``
    workers (local worker processes, or the Dask cluster's threads).

    The fewest batches that is a multiple of ``slots`` with none larger than ``cap``, never more
    batches than runs, sizes as equal as can be (they differ by at most 1, larger first). Every
    worker then gets the same share (both cores stay busy to the end), and each batch is as
    large as that allows, because a batch's cost is mostly per call, not per vehicle. When those
    batches would be smaller than ``minimum`` (``MIN_AUTOMATIC_BATCH_SIZE`` by default), every run
    runs alone (sizes of 1), which is faster. 100 runs on 2 workers: [50, 50]; 10 runs: [1] * 10;
    600 runs on 2 workers with cap 200: [150] * 4.
    """
    if count <= 0:
        return []
    slots, cap = max(int(slots), 1), max(int(cap), 1)
    minimum = MIN_AUTOMATIC_BATCH_SIZE if minimum is None else max(int(minimum), 1)
    batches = min(count, slots * math.ceil(count / (slots * cap)))
    size, larger = divmod(count, batches)
    if size + (larger > 0) < minimum:
        return [1] * count
    return [size + 1] * larger + [size] * (batches - larger)


def group_runs(keys: Sequence[Optional[Hashable]], slots: int,
               batch_size: Optional[int] = None,
               limits: Optional[Dict[Hashable, int]] = None) -> List[List[int]]:
    """Group run indices 0..len(keys)-1 into batches: runs with equal keys may share a batch;
    a None key runs alone. ``batch_size`` None: :func:`automatic_batch_sizes` for each group of
    equal keys; N: each group cut into batches of N (the last one shorter); 1: every run alone.
    ``limits``: key -> the most runs one batch of that key may carry (``simulation.batch.
    batch_size_limit``), which caps both the automatic size and N.

    The items come largest first (a long item started last would leave the other workers
    idle), then in the order of their first run; the runs of a batch are in campaign order.
    """
    groups: Dict[Hashable, List[int]] = {}
    items = []
    for index, key in enumerate(keys):
        if key is None or batch_size == 1:
            items.append([index])
        else:
            groups.setdefault(key, []).append(index)
    for key, members in groups.items():
        limit = max(1, (limits or {}).get(key, MAX_BATCH_SIZE))
        if batch_size is None:
            sizes = automatic_batch_sizes(len(members), slots,
                                          min(MAX_AUTOMATIC_BATCH_SIZE, limit))
        else:
            step = min(batch_size, limit)
            sizes = [min(step, len(members) - start) for start in range(0, len(members), step)]
        start = 0
        for size in sizes:
            items.append(members[start:start + size])
            start += size
    return sorted(items, key=lambda item: (-len(item), item[0]))


@dataclasses.dataclass
class BatchPlan:
    """How a campaign's runs are executed (:func:`plan_batches`)."""

    # Indices into the runs; an item of one run runs alone (execute_run), a longer one is a batch.
    items: List[List[int]]
    # Why runs were kept out of batches (``batch_refusal``'s reason) -> how many.
    refused: Dict[str, int]
    # The batch size asked for (None: automatic) and the workers the automatic rule counted.
    batch_size: Optional[int]
    slots: int

    def describe(self) -> List[str]:
        """What the campaign says about its batches (nothing when batching is off)."""
        if self.batch_size == 1 or not self.items:
            return []
        batches = [len(item) for item in self.items if len(item) > 1]
        alone = sum(1 for item in self.items if len(item) == 1)
        rule = (f"automatic for {self.slots} worker{'s' if self.slots != 1 else ''}"
                if self.batch_size is None else f"--batch-size {self.batch_size}")
        lines = []
        if batches:
            sizes = (f"{batches[0]}" if min(batches) == max(batches)
                     else f"{min(batches)} to {max(batches)}")
            lines.append(f"campaign: {sum(batches)} runs in {len(batches)} "
                         f"batch{'es' if len(batches) != 1 else ''} of {sizes} ({rule})")
        if alone:
            refused = sum(self.refused.values())
            why = [f"{count} refused by the batch runner: {reason}"
                   for reason, count in sorted(self.refused.items(), key=lambda kv: -kv[1])]
            if alone > refused:
                why.append(f"{alone - refused} share their structure with too few other runs "
                           f"to gain from a batch" if self.batch_size is None else
                           f"{alone - refused} share their structure with no other run")
            lines.append(f"campaign: {alone} runs not batched, run one at a time ("
                         + "; ".join(why) + ")")
        return lines


def _batching_key(spec: RunSpec):
    """(batch key, None, the most runs of a batch of that key or None) for a run that may share a
    batch, else (None, why not, None)."""
    try:
        from auv_drake.simulation.batch import batch_key, batch_refusal, batch_size_limit

        (scenario,) = run_scenarios([spec.to_dict()])
        reason = batch_refusal(scenario)
        if reason is not None:
            return None, str(reason), None
        key = batch_key(scenario)
        hash(key)
        try:
            limit = batch_size_limit(scenario)
        except ValueError:  # An invalid config: the batch's check (or the run alone) names it.
            limit = None
        return key, None, limit
    except Exception as error:  # The run alone will record what is wrong with it.
        text = str(error).splitlines()[0] if str(error) else ""
        return None, f"its scenario cannot be batched ({type(error).__name__}: {text[:120]})", None


def plan_batches(specs: Sequence[RunSpec], slots: int,
                 batch_size: Optional[int] = None) -> BatchPlan:
    """The :class:`BatchPlan` of ``specs`` for ``slots`` workers (see :func:`group_runs`).

    Each grid point's scenario is loaded once: its runs differ only in their seed, a number each
    vehicle of a batch carries, so they share its key and its refusal. ``batch_size=1`` loads
    nothing (every run alone, as before batching).
    """
    if batch_size == 1:
        return BatchPlan([[index] for index in range(len(specs))], {}, 1, slots)
    cache, keys, refused, limits = {}, [], {}, {}
    for spec in specs:
        point = (spec.source, spec.base_yaml,
                 repr([setting for setting in spec.settings if setting[0] != "seed"]))
        if point not in cache:
            cache[point] = _batching_key(spec)
        key, reason, limit = cache[point]
        # Wrapped, so that a batch key of None is still a key.
        keys.append(None if reason is not None else (key,))
        if reason is not None:
            refused[reason] = refused.get(reason, 0) + 1
        elif limit is not None:
            limits[(key,)] = limit
    return BatchPlan(group_runs(keys, slots, batch_size, limits), refused, batch_size, slots)
