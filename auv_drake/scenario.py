"""Scenarios: every choice of one run, typed, documented, and loadable from YAML.

A :class:`Scenario` holds the configuration of every block of the closed loop (vehicle, current,
faults, allocation, path, reference model, observer, controller), the simulator, the duration and
the seed. The built-in scenarios ``paper`` (Sec. IV of the paper: figure-8, Gauss-Markov current,
Eq. 41 ramp fault on thruster 1) and ``paper-no-fault`` are defined here; YAML files load with
Drake's typed YAML loader into the same dataclasses, so an unknown key, a wrong type or an
impossible value is an error that names the file, the key and the reason.

Seeds: the scenario's ``seed`` is the only one a user sets. It seeds the ocean-current noise and
the network's initial weights (the ``seed`` fields of those two configs are overwritten from it by
:func:`Scenario.seeded_components`) so that one number reproduces a run bit for bit.
"""


import copy
import dataclasses
import math
import os
from typing import List

import numpy as np
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.systems.analysis import SimulatorConfig

from auv_drake.allocation import ThrusterAllocationConfig
from auv_drake.controller import AdaptiveRnnControllerParameters
from auv_drake.current import GaussMarkovCurrentConfig
from auv_drake.faults import FaultConfig, paper_fault
from auv_drake.observer import SlidingModeObserverParameters
from auv_drake.paths import PathConfig
from auv_drake.plant import OdinParameters
from auv_drake.reference import ReferenceModelConfig

CURRENT_KINDS = ("gauss_markov", "constant", "none")


@dataclasses.dataclass
class CurrentScenarioConfig:
    """Which ocean current acts on the vehicle.

    kind: "gauss_markov" (Eq. 36, parameters in ``gauss_markov``), "constant" (``constant_velocity``
    in the world frame, m/s) or "none".
    """

    kind: str = "gauss_markov"
    gauss_markov: GaussMarkovCurrentConfig = dataclasses.field(
        default_factory=GaussMarkovCurrentConfig)
    # World-frame current [Vx, Vy, 0] in m/s, used when kind == "constant".
    constant_velocity: List[float] = dataclasses.field(
        default_factory=lambda: [0.0, 0.0, 0.0])

    def validate(self):
        if self.kind not in CURRENT_KINDS:
            raise ValueError(
                f"current.kind must be one of {CURRENT_KINDS}, got {self.kind!r}")
        if len(self.constant_velocity) != 3:
            raise ValueError(
                "current.constant_velocity must have 3 entries [Vx, Vy, 0], got "
                f"{len(self.constant_velocity)}")
        if not all(math.isfinite(v) for v in self.constant_velocity):
            raise ValueError("current.constant_velocity must be finite")
        if self.kind == "gauss_markov":
            self.gauss_markov.validate()


def default_simulator_config() -> SimulatorConfig:
    """The paper scenario's integrator: error-controlled RK3 (see the README's accuracy sweep)."""
    return SimulatorConfig(
        integration_scheme="runge_kutta3",
        max_step_size=0.01,
        accuracy=1e-4,
        use_error_control=True,
        target_realtime_rate=0.0,
        publish_every_time_step=False,
    )


INTEGRATION_SCHEMES = (
    "bogacki_shampine3", "explicit_euler", "implicit_euler", "radau1", "radau3",
    "runge_kutta2", "runge_kutta3", "runge_kutta5", "semi_explicit_euler",
    "velocity_implicit_euler",
)


@dataclasses.dataclass
class Scenario:
    """One closed-loop run, every block's configuration in one place.

    Units are SI throughout; angles in radians; thrusters numbered 1..4 as in the paper.
    """

    # A short name used in output folders and tables.
    name: str = "paper"
    # One line a reader sees in listings.
    description: str = ""
    # Simulated time, s (the paper does not state its horizon; 60 s, paper-notes §8).
    duration: float = 60.0
    # Master seed: ocean-current noise and initial network weights (recorded in metrics.json).
    seed: int = 0
    # Initial pose [x, y, psi] (m, m, rad); the vehicle starts at rest (Sec. IV).
    initial_pose: List[float] = dataclasses.field(
        default_factory=lambda: [0.05, 0.05, 0.01])
    vehicle: OdinParameters = dataclasses.field(default_factory=OdinParameters)
    current: CurrentScenarioConfig = dataclasses.field(default_factory=CurrentScenarioConfig)
    # Thruster faults; an empty list means healthy thrusters.
    faults: List[FaultConfig] = dataclasses.field(default_factory=list)
    allocation: ThrusterAllocationConfig = dataclasses.field(
        default_factory=ThrusterAllocationConfig)
    path: PathConfig = dataclasses.field(default_factory=PathConfig)
    reference: ReferenceModelConfig = dataclasses.field(default_factory=ReferenceModelConfig)
    observer: SlidingModeObserverParameters = dataclasses.field(
        default_factory=SlidingModeObserverParameters)
    controller: AdaptiveRnnControllerParameters = dataclasses.field(
        default_factory=AdaptiveRnnControllerParameters)
    simulator: SimulatorConfig = dataclasses.field(default_factory=default_simulator_config)
    # Period of the signal loggers, s; metrics and figures are computed on these samples.
    log_period: float = 0.01

    def validate(self):
        """Raise ValueError naming the first impossible value."""
        if not self.name:
            raise ValueError("scenario.name must not be empty")
        if not (self.duration > 0 and math.isfinite(self.duration)):
            raise ValueError(f"scenario.duration must be a positive number of seconds, "
                             f"got {self.duration}")
        if self.seed < 0:
            raise ValueError(f"scenario.seed must be >= 0, got {self.seed}")
        if len(self.initial_pose) != 3 or not all(math.isfinite(v) for v in self.initial_pose):
            raise ValueError("scenario.initial_pose must be 3 finite numbers [x, y, psi], got "
                             f"{self.initial_pose}")
        if not self.log_period > 0:
            raise ValueError(f"scenario.log_period must be > 0, got {self.log_period}")
        if self.simulator.integration_scheme not in INTEGRATION_SCHEMES:
            raise ValueError(
                f"scenario.simulator.integration_scheme {self.simulator.integration_scheme!r} "
                f"is not one of {INTEGRATION_SCHEMES}")
        if not self.simulator.max_step_size > 0:
            raise ValueError("scenario.simulator.max_step_size must be > 0, got "
                             f"{self.simulator.max_step_size}")
        if not self.simulator.accuracy > 0:
            raise ValueError(f"scenario.simulator.accuracy must be > 0, got "
                             f"{self.simulator.accuracy}")
        for label, part in (("vehicle", self.vehicle), ("current", self.current),
                            ("allocation", self.allocation), ("path", self.path),
                            ("reference", self.reference), ("observer", self.observer),
                            ("controller", self.controller)):
            try:
                part.validate()
            except ValueError as error:
                raise ValueError(f"scenario.{label}: {error}") from None
        for index, fault in enumerate(self.faults):
            try:
                fault.validate()
            except ValueError as error:
                raise ValueError(f"scenario.faults[{index}]: {error}") from None

    def seeded_components(self):
        """The current and controller configs with their seeds set from ``self.seed``."""
        current = copy.deepcopy(self.current)
        current.gauss_markov = dataclasses.replace(current.gauss_markov, seed=self.seed)
        controller = dataclasses.replace(self.controller, seed=self.seed)
        return current, controller

    def to_yaml(self) -> str:
        """The scenario as YAML that :func:`load_scenario` reads back to an equal scenario."""
        return yaml_dump_typed(self)


#: The observer design request behind :func:`lmi_observer_parameters` (Eq. 25 with the paper's
#: T2, eps0 = 1 and sigma = 0.5, decay rate 12 1/s, gains bounded by 5000). Reproduce with
#: ``auv-drake observer-design --decay-rate 12 --max-gain 5000``; the numbers below are that
#: design's output (SCS), stored so that a run needs no solver. ``tests/test_scenario.py`` checks
#: them against the independent LMI check.
LMI_OBSERVER_DESIGN_REQUEST = dict(eps0=1.0, sigma=0.5, decay_rate=12.0, max_gain=5000.0)
LMI_OBSERVER_L1 = 57.640438443296986
LMI_OBSERVER_L2 = 1380.6353365787486
LMI_OBSERVER_P_BLOCKS = (16.78495973, -0.43241733, 0.01715158)  # (p1, p2, p3) per axis


def lmi_observer_parameters() -> SlidingModeObserverParameters:
    """Observer gains from our LMI design (decay rate 12), used by the ``paper`` scenario.

    The paper's own gains (Eq. 38-39, the ``SlidingModeObserverParameters`` defaults) give a
    slow observer (A_o eigenvalues -0.84, -2.87): the velocity estimate error is then about
    1.5 times the network's estimation error, which the controller feeds back. The sweep in the
    README shows the tracking error and the velocity-estimate error falling as the designed decay
    rate rises; ``paper-observer-gains`` runs the paper's gains for comparison.
    """
    p1, p2, p3 = LMI_OBSERVER_P_BLOCKS
    identity = np.eye(3)
    P = np.block([[p1 * identity, p2 * identity], [p2 * identity, p3 * identity]])
    return SlidingModeObserverParameters(
        L1=[LMI_OBSERVER_L1] * 3, L2=[LMI_OBSERVER_L2] * 3, P=P.tolist())


def paper_scenario() -> Scenario:
    """Sec. IV of the paper: figure-8 (Eq. 40), current (Eq. 36), 50 % ramp on thruster 1 (Eq. 41).

    Observer gains from our LMI design (:func:`lmi_observer_parameters`).
    """
    return Scenario(
        name="paper",
        description="Paper Sec. IV: figure-8, Gauss-Markov current, thruster 1 ramps to 50 % loss "
                    "from t = 20 s (LMI-designed observer gains)",
        faults=[paper_fault()],
        observer=lmi_observer_parameters(),
    )


def paper_no_fault_scenario() -> Scenario:
    """The paper's case with healthy thrusters (the paper's no-fault comparison)."""
    scenario = paper_scenario()
    scenario.name = "paper-no-fault"
    scenario.description = "Paper Sec. IV without the thruster fault (LMI-designed observer gains)"
    scenario.faults = []
    return scenario


def paper_observer_gains_scenario() -> Scenario:
    """The paper's case with the paper's own observer gains (Eq. 38-39)."""
    scenario = paper_scenario()
    scenario.name = "paper-observer-gains"
    scenario.description = "Paper Sec. IV with the paper's printed observer gains (Eq. 38-39)"
    scenario.observer = SlidingModeObserverParameters()
    return scenario


BUILTIN_SCENARIOS = {
    "paper": paper_scenario,
    "paper-no-fault": paper_no_fault_scenario,
    "paper-observer-gains": paper_observer_gains_scenario,
}


def load_scenario(name_or_path: str) -> Scenario:
    """A built-in scenario by name, or a YAML file loaded over ``paper-no-fault``.

    A file states only what differs from the paper's case without its fault (so a file lists
    every fault it wants; ``diagrams/scenarios/paper.yaml`` adds the Eq. 41 ramp).

    Raises ValueError naming the file, the key and the reason for an unknown key, a wrong type or
    an impossible value.
    """
    if name_or_path in BUILTIN_SCENARIOS:
        scenario = BUILTIN_SCENARIOS[name_or_path]()
        scenario.validate()
        return scenario
    if not os.path.exists(name_or_path):
        raise ValueError(
            f"{name_or_path!r} is neither a built-in scenario ({', '.join(BUILTIN_SCENARIOS)}) "
            "nor an existing YAML file")
    try:
        scenario = yaml_load_typed(schema=Scenario, filename=name_or_path,
                                   defaults=paper_no_fault_scenario())
    except (RuntimeError, ValueError, TypeError) as error:
        raise ValueError(f"{name_or_path}: {error}") from None
    try:
        scenario.validate()
    except ValueError as error:
        raise ValueError(f"{name_or_path}: {error}") from None
    return scenario
