"""Thruster dynamics: a first-order lag with a rate limit between the allocation's command and
the fault injector.

The paper (and the default scenarios) take the commanded thrust as delivered instantly. A real
thruster's propeller must spin up: ``ThrusterDynamics`` delivers

    thrust_dot_i = clamp((commanded_i - thrust_i) / time_constant_i, -rate_limit_i, rate_limit_i)

per thruster, so a small step is followed with time constant ``time_constant`` and a large one
at the slew rate ``rate_limit`` (the lag's rate ``|step| / time_constant`` exceeds the limit for
steps larger than ``rate_limit * time_constant``, 60 N with the defaults).

Default figures (``ThrusterDynamicsConfig``): 0.15 s and 400 N/s, the values proposed
for the sensor presets. No published figure for ODIN's own thrusters was found (searched: ROV
and AUV thruster identification, simulator thruster models). What was found agrees on the
order of magnitude only: the thruster models of UUV Simulator (Yoerger et al. 1990; Bessa et
al.) are propeller-speed models whose parameters are vehicle-specific, and Blue Robotics users
report about 0.1 s from a new command to a change of a T200's output
(discuss.bluerobotics.com/t/response-time-and-minimum-rotation-speed-for-t200-with-basic-esc).
A 0.15 s time constant and 400 N/s (the full +-100 N range in 0.5 s) are therefore assumptions
of the right order for a small electric thruster, not measurements; set them per thruster.
"""

import dataclasses
import numbers

import numpy as np

from pydrake.math import max as drake_max
from pydrake.math import min as drake_min
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from auv_drake.blocks.stacked import batch_rows, check_batch_size, frozen
from auv_drake.model.thruster_layout import default_num_thrusters
from auv_drake.model.validation import MAX_TIME, MIN_PERIOD, check_bool, check_config, \
    check_vector

#: Largest thrust rate limit, N/s.
MAX_RATE_LIMIT = 1e9

#: Default first-order time constant of a thruster, s (see the module doc).
DEFAULT_TIME_CONSTANT = 0.15
#: Default rate limit of a thruster's thrust, N/s (see the module doc).
DEFAULT_RATE_LIMIT = 400.0


@dataclasses.dataclass
class ThrusterDynamicsConfig:
    """First-order lag and rate limit of each horizontal thruster (module doc for the sources).

    Off by default: the paper's scenarios deliver the command instantly.
    """

    # Whether the lag sits between the allocation and the fault injector.
    enabled: bool = False
    # Time constant of each thruster's first-order lag, s (> 0, >= 1e-4: a faster thruster is
    # an instant one, ``enabled: false``; 5e-324 made 1 / tau infinite), one entry per thruster
    # (default: one per thruster of the default vehicle).
    time_constant: list[float] = dataclasses.field(
        default_factory=lambda: [DEFAULT_TIME_CONSTANT] * default_num_thrusters())
    # Largest rate of change of each thruster's thrust, N/s (> 0), one entry per thruster.
    rate_limit: list[float] = dataclasses.field(
        default_factory=lambda: [DEFAULT_RATE_LIMIT] * default_num_thrusters())
    # Whether the hedge also sees what the lag and rate limit hold back (B * thrust_shortfall,
    # read by the diagram wiring; true: "the hedge sees what the thrusters can really
    # deliver"). False: the hedge sees only what saturation cut, as without thruster dynamics.
    # With hedging gain g the lag term closes a loop command -> shortfall -> reference
    # acceleration -> command of gain about -g per controller period (the shortfall of a new
    # command is the whole change, the lagged thrust has not moved yet): it rings at the
    # controller's Nyquist frequency, amplifying a noisy estimate's command changes up to
    # 1 / (1 - g) (5x at the default g = 0.8). ReferenceModelConfig.hedge_feedforward false
    # opens that loop (the hedge then slows the reference's state only) and keeps this term.
    hedge_lag_shortfall: bool = True

    def validate(self, num_thrusters: int | None = None, key: str = "") -> None:
        """Raises ValueError naming the field if a value is out of range; ``num_thrusters``:
        the vehicle's n (None: one entry per thruster of ``time_constant``)."""
        name = key or type(self).__name__
        if num_thrusters is None:
            lengths = [len(value) if hasattr(value, "__len__") and not isinstance(
                value, (str, bytes)) else None for value in (self.time_constant, self.rate_limit)]
            if None not in lengths and lengths[0] != lengths[1]:
                raise ValueError(f"{name}.time_constant and {name}.rate_limit must have one entry "
                                 f"per thruster each, got {lengths[0]} and {lengths[1]}")
            num_thrusters = lengths[0] or 0
        check_bool(f"{name}.enabled", self.enabled)
        check_bool(f"{name}.hedge_lag_shortfall", self.hedge_lag_shortfall)
        for field, smallest, largest in (("time_constant", MIN_PERIOD, MAX_TIME),
                                         ("rate_limit", None, MAX_RATE_LIMIT)):
            check_vector(f"{name}.{field}", getattr(self, field), num_thrusters,
                         labels="one per thruster", minimum=0.0, strict=True, floor=smallest,
                         ceiling=largest)


def thrust_derivatives(thrust, commanded, inverse_time_constant, rate_limit) -> np.ndarray:
    """``u_dot_i = clamp((u_c,i - u_i) / time_constant_i, -rate_limit_i, rate_limit_i)``.

    ``thrust`` u and ``commanded`` u_c: one vehicle's (n,) (float, AutoDiffXd or Expression:
    pydrake.math.min/max per thruster, so the single block traces), or a float batch (N, n)
    (numpy's minimum/maximum on the rows, the same IEEE result); ``inverse_time_constant``
    (1 / s) and ``rate_limit`` (N/s): one entry per thruster. Returns u_dot, N/s, u's shape.
    """
    if np.ndim(thrust) > 1:
        limit = np.asarray(rate_limit, dtype=float)
        return np.maximum(-limit, np.minimum(limit, (np.asarray(commanded) - thrust)
                                             * np.asarray(inverse_time_constant, dtype=float)))
    return np.array([
        drake_max(-limit, drake_min(limit, (u_c - u) * inverse_tau))
        for u, u_c, inverse_tau, limit in zip(
            thrust, commanded, inverse_time_constant, rate_limit)])


def thrust_scale_of(upper_limits, lower_limits) -> np.ndarray:
    """Each thruster's unit of the lag's state, N: the power of two at or above the larger of
    its forward and reverse thrust limits' magnitudes (128 N for ODIN's 100 N; 1 N where both
    are infinite or zero). A power of two, so that scaling the state is exact in floating
    point: the lag's arithmetic is that of a state in newtons."""
    scale = np.maximum(np.abs(np.asarray(upper_limits, dtype=float)),
                       np.abs(np.asarray(lower_limits, dtype=float)))
    usable = np.isfinite(scale) & (scale > 0.0)
    return np.where(usable, np.exp2(np.ceil(np.log2(np.where(usable, scale, 1.0)))), 1.0)


def thrust_shortfall(commanded, thrust) -> np.ndarray:
    """``u_c - u``: what the thrusters have not yet delivered, N ((n,) or a batch's (N, n))."""
    return commanded - thrust


@TemplateSystem.define("ThrusterDynamics_")
def ThrusterDynamics_(T):

    class Impl(LeafSystem_[T]):
        """Rate-limited first-order lag of each thruster's thrust, for N >= 1 vehicles
        (``batch_size``; ``auv_drake.blocks.stacked`` for the stacking).

        Input ports (vehicles stacked):
          - ``"commanded_thrust"`` (n N, N): the allocation's (saturated) command u_c (n =
            ``num_thrusters``; None: the length of the config's ``time_constant``).
          - ``"active"`` (N; only when N > 1): 1 to integrate a vehicle's lag, 0 to freeze it
            (zero derivatives).
        Continuous state:
          - the thrust each thruster delivers to the fault injector, as a fraction of its
            ``thrust_scale``: u / thrust_scale (n N, dimensionless); 0 at start. Drake's error
            control holds every state to one accuracy in the state's own units: a thrust in
            newtons (up to ~100 N) would be held 100 times tighter than the plant's metres (three
            times the integrator steps on the sensor presets); a fraction of full thrust is
            held like them.
        Output ports:
          - ``"thrust"`` (n N, N): u = thrust_scale * state (no feedthrough).
          - ``"thrust_shortfall"`` (n N, N): ``u_c - u``, what the thrusters have not yet
            delivered (direct feedthrough from the command). ``B * shortfall`` is the force the
            hedge must remove so the reference model sees what the thrusters really deliver.
        Dynamics, per thruster i:
          ``u_dot_i = clamp((u_c,i - u_i) / time_constant_i, -rate_limit_i, rate_limit_i)``.

        Parameters: a ``ThrusterDynamicsConfig`` shared by the vehicles (validated; ``enabled``
        is not read here: the diagram decides whether to add the block); ``thrust_scale``: each
        thruster's unit of the state, N (in [1e-6, 1e9]; the diagram gives ``thrust_scale_of``
        its thrust limits; None: 1 N, the state is the thrust itself). Scalar-convertible; for
        N = 1 the clamp is ``pydrake.math.min/max``, so the block traces to a
        ``SymbolicVectorSystem``; for N > 1 it is numpy's on the (N, n) rows.
        """

        def _construct(self, config=None, num_thrusters: int | None = None, batch_size: int = 1,
                       thrust_scale=None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.batch_size = N = check_batch_size(batch_size)
            config = ThrusterDynamicsConfig() if config is None else config
            if not isinstance(config, ThrusterDynamicsConfig):
                raise TypeError(f"ThrusterDynamics config must be a ThrusterDynamicsConfig, got "
                                f"{type(config).__name__}")
            if num_thrusters is None:
                num_thrusters = len(config.time_constant)
            if not isinstance(num_thrusters, numbers.Integral) or num_thrusters < 1:
                raise ValueError(
                    f"ThrusterDynamics num_thrusters must be >= 1, got {num_thrusters!r}")
            check_config(config, num_thrusters)
            for field in ("time_constant", "rate_limit"):  # even for a plan's trusted config
                if len(getattr(config, field)) != num_thrusters:
                    raise ValueError(
                        f"ThrusterDynamics: thruster_dynamics.{field} must have {num_thrusters} "
                        f"entries (one per thruster of the vehicle), got "
                        f"{len(getattr(config, field))}")
            self.config = dataclasses.replace(config, time_constant=list(config.time_constant),
                                              rate_limit=list(config.rate_limit))
            self._num_thrusters = int(num_thrusters)
            self._inverse_time_constant = [1.0 / float(tau) for tau in config.time_constant]
            self._rate_limit = [float(limit) for limit in config.rate_limit]
            if thrust_scale is None:
                thrust_scale = [1.0] * num_thrusters
            check_vector("ThrusterDynamics thrust_scale", thrust_scale, num_thrusters,
                         labels="one per thruster", minimum=0.0, strict=True, floor=1e-6,
                         ceiling=MAX_RATE_LIMIT)
            self.thrust_scale = [float(scale) for scale in thrust_scale]
            # u = state * scale, state_dot = u_dot * (1 / scale), over the N stacked vehicles.
            self._scale = np.tile(self.thrust_scale, N)
            self._inverse_scale = 1.0 / self._scale
            if N > 1:  # the (N, n) rows' parameters, as arrays once
                self._inverse_time_constant_array = np.array(self._inverse_time_constant)
                self._rate_limit_array = np.array(self._rate_limit)

            self.commanded_thrust_input_port = self.DeclareVectorInputPort(
                "commanded_thrust", num_thrusters * N)
            self.active_input_port = (self.DeclareVectorInputPort("active", N) if N > 1
                                      else None)
            self.DeclareContinuousState(BasicVector_[T](np.zeros(num_thrusters * N)))
            self.thrust_output_port = self.DeclareVectorOutputPort(
                "thrust", num_thrusters * N, self._calc_thrust,
                prerequisites_of_calc={self.xc_ticket()})
            self.thrust_shortfall_output_port = self.DeclareVectorOutputPort(
                "thrust_shortfall", num_thrusters * N, self._calc_thrust_shortfall,
                prerequisites_of_calc={self.xc_ticket(),
                                       self.commanded_thrust_input_port.ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.config, other._num_thrusters, other.batch_size,
                            other.thrust_scale, converter=converter)

        def get_commanded_thrust_input_port(self):
            return self.commanded_thrust_input_port

        def thrust_derivatives(self, thrust, commanded):
            """u_dot (n, N/s) for the delivered thrust u and the command u_c; scalar-generic
            (``thrust_derivatives`` of this module)."""
            return thrust_derivatives(thrust, commanded, self._inverse_time_constant,
                                      self._rate_limit)

        def delivered_thrust(self, context):
            """u, N: the state times ``thrust_scale`` (n N)."""
            return context.get_continuous_state_vector().CopyToVector() * self._scale

        def set_delivered_thrust(self, context, thrust):
            """Sets the state so that the block delivers ``thrust`` (n N, N)."""
            context.SetContinuousState(np.asarray(thrust) * self._inverse_scale)

        def DoCalcTimeDerivatives(self, context, derivatives):
            N = self.batch_size
            thrust = self.delivered_thrust(context)
            commanded = self.commanded_thrust_input_port.Eval(context)
            if N == 1:
                derivatives.get_mutable_vector().SetFromVector(
                    self.thrust_derivatives(thrust, commanded) * self._inverse_scale)
                return
            thrust_dot = thrust_derivatives(
                batch_rows(thrust, N), batch_rows(commanded, N),
                self._inverse_time_constant_array, self._rate_limit_array)
            derivatives.get_mutable_vector().SetFromVector(
                frozen(thrust_dot, self.active_input_port.Eval(context)).ravel()
                * self._inverse_scale)

        def _calc_thrust(self, context, output):
            output.SetFromVector(self.delivered_thrust(context))

        def _calc_thrust_shortfall(self, context, output):
            output.SetFromVector(thrust_shortfall(
                self.commanded_thrust_input_port.Eval(context), self.delivered_thrust(context)))

    return Impl


ThrusterDynamics = ThrusterDynamics_[None]
