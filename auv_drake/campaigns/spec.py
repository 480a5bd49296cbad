"""What a campaign runs: :class:`RunSpec`, the ``--set KEY=V1,V2`` grammar, and the expansion of
scenarios x grid points x seeds into RunSpecs.

A RunSpec holds its base scenario (a built-in name, or a file's YAML text) and the typed settings
applied to it (``(dotted key, value)`` pairs: the grid point's values, the duration and the seed),
and is keyed by ``run_id`` (:func:`run_id_of`), a hash of the resulting scenario and the seed. A
worker loads the base and applies the settings itself (:func:`run_scenarios`), so nothing of Drake
is ever pickled, and the same spec gives the same result bit for bit on any backend. :func:`code_version` names the code
that produced a result, so that a resumed campaign reruns what other code recorded.
"""

import copy
import dataclasses
import functools
import hashlib
import importlib.metadata
import itertools
import math
import pathlib
import time
from typing import Dict, Iterable, List, Optional, Sequence, Tuple

from auv_drake.model.thruster_layout import default_num_thrusters
from auv_drake.model.vehicle import DEFAULT_VEHICLE_NAME
from auv_drake.model.validation import check_integer

#: Seeds are unsigned 32-bit integers (what every seeded draw and the Parquet column hold).
MAX_SEED = 2**32 - 1
#: The most runs one campaign expands to; larger requests are refused before anything is built
#: (each run holds its settings and shares its base scenario's text).
MAX_CAMPAIGN_RUNS = 1_000_000
#: The grid key whose values are whole vehicles (``--set vehicle=odin,bluerov2_heavy``).
VEHICLE_KEY = "vehicle"
#: How often a long expansion prints its progress, s.
EXPANSION_PROGRESS_PERIOD_S = 2.0


@dataclasses.dataclass
class RunSpec:
    """One run of a campaign: its base scenario, the typed settings applied to it, and what it is
    in the campaign."""

    # Hash of the run's scenario and seed (the key that makes resuming work; :func:`run_id_of`).
    run_id: str
    # The scenario's name.
    scenario: str
    # Where the scenario came from (a built-in name or a file path).
    source: str
    controller_kind: str
    seed: int
    # The grid values applied, dotted key -> value (the campaign's labels of the run).
    overrides: Dict[str, object]
    # The base scenario's YAML text, or None for the built-in scenario named ``source``.
    base_yaml: Optional[str]
    # What a worker sets on the base, in order: (dotted key, value) pairs checked as ``--set``
    # values are (:func:`apply_override`); the duration (when set) and the seed are among them.
    settings: Tuple[Tuple[str, object], ...]
    # The vehicle's thrusters (the per-thruster columns of a row whose run has no metrics).
    num_thrusters: int = dataclasses.field(default_factory=default_num_thrusters)
    # The vehicle's name (``VehicleConfig.name``).
    vehicle: str = DEFAULT_VEHICLE_NAME

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@functools.lru_cache(maxsize=None)
def code_version(package_dir: Optional[str] = None) -> str:
    """What produced a row: the first 12 hex digits of sha256 over every ``.py`` source of the
    ``auv_drake`` package (or of ``package_dir``), subpackages included, each named by its path
    relative to the package and taken in sorted order, and the installed Drake version. Recorded
    in each row; a resumed campaign reruns the runs another code version recorded."""
    package_dir = (pathlib.Path(package_dir) if package_dir is not None
                   else pathlib.Path(__file__).resolve().parent.parent)
    digest = hashlib.sha256()
    sources = sorted((path.relative_to(package_dir).as_posix(), path)
                     for path in package_dir.rglob("*.py"))
    for name, path in sources:
        digest.update(name.encode() + b"\0" + path.read_bytes() + b"\0")
    try:
        drake = importlib.metadata.version("drake")
    except importlib.metadata.PackageNotFoundError:
        drake = "unknown"
    digest.update(f"drake={drake}".encode())
    return digest.hexdigest()[:12]


def run_key(yaml_text: str, seed: int) -> str:
    """The run's key: the first 16 hex digits of sha256(seed, scenario YAML)."""
    return hashlib.sha256(f"seed={int(seed)}\n{yaml_text}".encode()).hexdigest()[:16]


def run_id_of(scenario, seed: int) -> str:
    """The ``run_id`` of ``scenario`` run at ``seed``: :func:`run_key` of its YAML with the seed
    set to 0 (the runs of one grid point share that text) and of ``seed``."""
    return run_key(dataclasses.replace(scenario, seed=0).to_yaml(), seed)


@functools.lru_cache(maxsize=16)
def _base_scenario(source: str, base_yaml: Optional[str]):
    from auv_drake.simulation.scenario import load_scenario, load_scenario_text
    # Not validated here: a grid point is, once its settings are applied (expand_campaign), and
    # a worker's runs are when their plan is made (run_scenario, simulate_batch).
    if base_yaml is None:
        return load_scenario(source, validate=False)
    return load_scenario_text(base_yaml, source=source, validate=False)


def run_scenarios(specs: Sequence[dict]) -> list:
    """The scenarios of RunSpecs (as dicts): each base loaded once per process and its settings
    applied as typed values (:func:`apply_override`), not validated (the plan of the run or the
    batch that simulates them is). ValueError names the run and the reason."""
    points, scenarios = {}, []
    for spec in specs:
        settings = [tuple(setting) for setting in spec["settings"]]
        seed = dict(settings).get("seed", spec["seed"])
        rest = [(key, value) for key, value in settings if key != "seed"]
        point_key = (spec["source"], spec["base_yaml"], repr(rest))
        try:
            if point_key not in points:
                scenario = copy.deepcopy(_base_scenario(spec["source"], spec["base_yaml"]))
                for key, value in rest:
                    apply_override(scenario, key, value)
                points[point_key] = scenario
            check_integer("scenario.seed", seed, 0, MAX_SEED)
        except ValueError as error:
            raise ValueError(f"run {spec['run_id']}: {error}") from None
        scenarios.append(dataclasses.replace(points[point_key], seed=int(seed)))
    return scenarios


def run_scenario_of(spec: dict):
    """The scenario of one RunSpec (as a dict; see :func:`run_scenarios`)."""
    return run_scenarios([spec])[0]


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


def parse_value(text: str, key: str = ""):
    """A YAML scalar or flow list: "40" -> 40, "[5, 5, 5]" -> [5, 5, 5], "pid" -> "pid".

    The value passes the checks a scenario file does (``auv_drake.model.yaml_check``: YAML syntax,
    no tag outside the core schema, no undefined alias, no YAML-1.1-only number) and must be one
    value: text after it (a block scalar's next line ``seed: 7``) is refused, not dropped.
    ValueError names ``--set KEY`` and the value.
    """
    import yaml
    from pydrake.common.yaml import yaml_load_data

    from auv_drake.model.validation import excerpt
    from auv_drake.model.yaml_check import check_yaml_text
    source = f"--set {key}={excerpt(text)}" if key else f"--set value {excerpt(text)}"
    wrapped = f"value: {text}"
    try:
        root = yaml.compose(wrapped, Loader=yaml.SafeLoader)
    except yaml.YAMLError:
        root = None   # check_yaml_text below says what is wrong with the value
    if isinstance(root, yaml.MappingNode) and len(root.value) > 1:
        extra = root.value[1][0]
        raise ValueError(
            f"{source}: holds more than one YAML value (line {extra.start_mark.line + 1} "
            f"starts another, {excerpt(extra.value)}); a --set value is one number, string or "
            "[list]")
    check_yaml_text(text, source)
    try:
        return yaml_load_data(data=wrapped)["value"]
    except (RuntimeError, yaml.YAMLError) as error:
        problem = getattr(error, "problem", None) or str(error).splitlines()[0]
        raise ValueError(f"{source}: not one YAML value ({problem}); quote a string that "
                         "holds ': ' or starts with a special character") from None


def parse_assignment(text: str):
    """ "controller.k=20,40" -> ("controller.k", [20, 40])."""
    if "=" not in text:
        raise ValueError(f"--set {text!r}: expected KEY=VALUE[,VALUE...], e.g. controller.k=20,40")
    key, values = text.split("=", 1)
    key = key.strip()
    if not key:
        raise ValueError(f"--set {text!r}: empty key")
    texts = split_top_level(values)
    if not all(texts):  # an empty value; an explicit null (an optional key unset) is a value
        raise ValueError(f"--set {text!r}: every value must be given (null for none)")
    return key, [parse_value(value, key) for value in texts]


def parse_seeds(text: str, max_count: int = MAX_CAMPAIGN_RUNS) -> List[int]:
    """ "0-99" -> 0..99; "1,5,7" -> [1, 5, 7]; "0-3,10" -> [0, 1, 2, 3, 10].

    Every seed must be in [0, MAX_SEED]; more than ``max_count`` seeds are refused before the
    list is built. ValueError names the flag and the reason.
    """
    if not text or not text.strip():
        raise ValueError(f"--seeds {text!r}: no seeds given (leave --seeds out to run each "
                         "scenario at its own seed)")
    from auv_drake.model.yaml_check import is_integer_text
    ranges: List[Tuple[int, int]] = []
    for part in split_top_level(text):
        try:
            bounds = part.split("-", 1) if "-" in part[1:] else [part]
            if not all(is_integer_text(value.strip()) for value in bounds):
                raise ValueError
            low, high = int(bounds[0]), int(bounds[-1])
            if high < low:
                raise ValueError
        except ValueError:
            raise ValueError(f"--seeds {text!r}: expected integers and ranges like 0-99,"
                             f"120") from None
        if low < 0:
            raise ValueError(f"--seeds {text!r}: seeds must be >= 0")
        if high > MAX_SEED:
            raise ValueError(f"--seeds {text!r}: seeds must be <= {MAX_SEED} (2**32 - 1), "
                             f"got {high}")
        ranges.append((low, high))
    count = sum(high - low + 1 for low, high in ranges)
    if count > max_count:
        raise ValueError(f"--seeds {text!r}: {count} seeds; a campaign holds at most "
                         f"{max_count} runs")
    return [seed for low, high in ranges for seed in range(low, high + 1)]


def parse_grid(assignments: Iterable[str]) -> Dict[str, list]:
    """The grid of repeated ``--set KEY=V1,V2`` flags; a key given twice is refused (give all
    its values in one flag) rather than one silently replacing the other."""
    grid: Dict[str, list] = {}
    for text in assignments:
        key, values = parse_assignment(text)
        if key in grid:
            raise ValueError(f"--set {key} is given twice ({key}="
                             f"{','.join(map(str, grid[key]))} and --set {text}); give all its "
                             f"values in one --set {key}=V1,V2,...")
        grid[key] = values
    return grid


def apply_override(scenario, key: str, value) -> None:
    """Set the dotted ``key`` (e.g. "controller.k", "faults[0].loss") of ``scenario`` to ``value``.

    The value is checked against the field's type like a YAML file is (ValueError naming the
    key); the ranges are checked later by ``Scenario.validate``.
    """
    from auv_drake.model.yaml_check import check_yaml_data, schema_fields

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

    from auv_drake.model.yaml_check import optional_item
    if optional_item(schema) is not None:
        return None if value is None else _coerce(value, optional_item(schema))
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
                    duration: Optional[float] = None, stream=None,
                    max_runs: int = MAX_CAMPAIGN_RUNS,
                    vehicle: Optional[str] = None, warning_stream=None) -> List[RunSpec]:
    """Every combination of scenario x grid point x seed, as RunSpecs (duplicates dropped).

    ``scenarios``: built-in names or YAML files (``scenario.load_scenario``). ``seeds``: None runs
    each scenario at its own seed (or at the grid's ``seed`` values). ``grid``: dotted key ->
    values (``controller_kind`` is a key like any other). ``duration``: override every
    scenario's duration, s. ``stream``: where a progress line goes every
    ``EXPANSION_PROGRESS_PERIOD_S`` while a long
    expansion runs (None: silent). More than ``max_runs`` runs are refused before any is built;
    ``seeds`` with a ``seed`` grid key, or ``duration`` with a ``duration`` key, are refused
    (one would silently relabel the other). ``vehicle`` (``--vehicle``: a shipped vehicle's name or
    a vehicle file) replaces every scenario's vehicle: each base is then the scenario with that
    vehicle, as YAML (the workers need not read the vehicle's file); so is a scenario file whose
    ``vehicle:`` names one (a relative file is found beside the scenario). ``warning_stream``: where
    each distinct warning of ``simulation.feasibility.feasibility_warnings`` over the campaign's
    scenarios goes, once, after the expansion and before any run (None: not checked).

    Each run holds its base (a built-in name, or the file's text) and its typed settings; each
    grid point is validated and rendered to YAML once, for the run ids of its seeds.
    """
    from auv_drake.simulation.scenario import (BUILTIN_SCENARIOS, load_scenario,
                                               read_scenario_file, replaced_blocks_refusal)
    from auv_drake.simulation.vehicle_choice import names_vehicle_file

    grid = dict(grid or {})
    if seeds is not None and "seed" in grid:
        raise ValueError(f"--seeds and --set seed={','.join(map(str, grid['seed']))} both set "
                         "the seed; give one of them")
    if duration is not None and "duration" in grid:
        raise ValueError(f"--duration {duration:g} and --set duration="
                         f"{','.join(map(str, grid['duration']))} both set the duration; give "
                         "one of them")
    if seeds is not None:
        seeds = list(seeds)
        if not seeds:
            raise ValueError("--seeds: no seeds given")
        for seed in seeds:
            check_integer("seed", seed, 0, MAX_SEED)
    for key, values in grid.items():
        if not values:
            raise ValueError(f"--set {key}: no values given")
    keys = list(grid)
    total = len(scenarios) * math.prod(len(grid[key]) for key in keys) * \
        (len(seeds) if seeds is not None else 1)
    if total > max_runs:
        raise ValueError(f"the campaign has {total} runs ({len(scenarios)} scenarios x "
                         + "".join(f"{len(grid[key])} {key} x " for key in keys)
                         + f"{len(seeds) if seeds is not None else 1} seeds); at most "
                         f"{max_runs} are allowed")
    specs, seen = [], set()
    warnings, checked = [], set()
    built, last_report, start = 0, time.perf_counter(), time.perf_counter()
    vehicles = _grid_vehicles(grid.get(VEHICLE_KEY), vehicle)
    for source in scenarios:
        if vehicle is not None:
            base_yaml = load_scenario(source, vehicle=vehicle).to_yaml()
        elif source in BUILTIN_SCENARIOS:
            base_yaml = None
        else:
            base_yaml = read_scenario_file(source)
            if names_vehicle_file(base_yaml):
                # The vehicle is read here, from the scenario file's folder, and inlined.
                base_yaml = load_scenario(source, validate=False).to_yaml()
        base = _base_scenario(source, base_yaml)
        refusal = replaced_blocks_refusal(base, source)
        if refusal:
            raise ValueError(refusal)
        # --set vehicle=NAME|FILE: one base per vehicle, the vehicle inlined (as --vehicle's).
        vehicle_bases = {name: load_scenario(source, vehicle=config, validate=False).to_yaml()
                         for name, config in vehicles.items()}
        for values in itertools.product(*(grid[key] for key in keys)):
            overrides = dict(zip(keys, values))
            settings = [(key, value) for key, value in overrides.items()
                        if key not in ("seed", VEHICLE_KEY)]
            point_yaml, point_base = base_yaml, base
            if VEHICLE_KEY in overrides:
                point_yaml = vehicle_bases[overrides[VEHICLE_KEY]]
                point_base = _base_scenario(source, point_yaml)
            if duration is not None:
                settings.append(("duration", float(duration)))
            scenario = copy.deepcopy(point_base)
            for key, value in settings:
                apply_override(scenario, key, value)
            if "seed" in overrides:
                apply_override(scenario, "seed", overrides["seed"])
            point_seeds = seeds if seeds is not None else [scenario.seed]
            scenario.seed = int(point_seeds[0])
            described = ", ".join(f"{k}={v}" for k, v in overrides.items())
            if scenario.replaced_blocks and not base.replaced_blocks:
                raise ValueError(
                    f"--set replaced_blocks: a campaign cannot replace blocks (a replaced block "
                    f"is a Python class that a scenario's YAML cannot build); replace them from "
                    f"Python with run_scenario(scenario, block_replacements={{...}})")
            try:
                check_integer("seed", scenario.seed, 0, MAX_SEED)
                scenario.validate()
            except ValueError as error:
                raise ValueError(f"{source} with {described or 'no overrides'}: {error}") \
                    from None
            if warning_stream is not None:
                _collect_feasibility_warnings(scenario, warnings, checked)
            point_text = dataclasses.replace(scenario, seed=0).to_yaml()
            for seed in point_seeds:
                built += 1
                run_id = run_key(point_text, seed)
                if run_id in seen:
                    continue
                seen.add(run_id)
                specs.append(RunSpec(run_id=run_id, scenario=scenario.name, source=source,
                                     controller_kind=scenario.controller_kind, seed=int(seed),
                                     overrides=overrides, base_yaml=point_yaml,
                                     settings=tuple(settings) + (("seed", int(seed)),),
                                     num_thrusters=(scenario.vehicle.thruster_matrix_array()
                                                    .shape[1]),
                                     vehicle=scenario.vehicle.name))
                now = time.perf_counter()
                if stream is not None and now - last_report >= EXPANSION_PROGRESS_PERIOD_S:
                    last_report = now
                    print(f"campaign: expanding, {built} of {total} runs built "
                          f"({now - start:.0f} s)", file=stream, flush=True)
    for warning in warnings:
        print(f"auv-drake: warning: {warning}", file=warning_stream, flush=True)
    return specs


def _grid_vehicles(values, vehicle) -> dict:
    """``--set vehicle=V1,V2``'s values (shipped vehicles' names or vehicle files) -> their
    validated VehicleConfigs, each file read once here ({} without the key)."""
    from auv_drake.model.vehicle_files import load_vehicle

    if values is None:
        return {}
    if vehicle is not None:
        raise ValueError(f"--vehicle {vehicle} and --set {VEHICLE_KEY}="
                         f"{','.join(map(str, values))} both set the vehicle; give one of them")
    vehicles = {}
    for value in values:
        if not isinstance(value, str):
            raise ValueError(f"--set {VEHICLE_KEY}: expected a shipped vehicle's name or a "
                             f"vehicle YAML file, got {value!r} (set a vehicle's fields one by "
                             f"one: --set {VEHICLE_KEY}.mass=12,15)")
        vehicles[value] = load_vehicle(value, f"--set {VEHICLE_KEY}")
    return vehicles


def _collect_feasibility_warnings(scenario, warnings: list, checked: set) -> None:
    """Append to ``warnings`` the feasibility warnings of ``scenario`` not already in it; the
    check runs once for each distinct set of what it reads (``checked``: their keys)."""
    from auv_drake.simulation.feasibility import feasibility_warnings

    key = repr((scenario.name, scenario.vehicle, scenario.allocation.thrust_limits,
                scenario.allocation.reverse_thrust_limits, scenario.thruster_dynamics,
                scenario.path, scenario.current,
                scenario.duration, scenario.faults))
    if key in checked:
        return
    checked.add(key)
    for warning in feasibility_warnings(scenario):
        if warning not in warnings:
            warnings.append(warning)
