"""N adaptive RNN controllers (Eq. 12, 26-29) in one sampled system."""

import dataclasses

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem

from auv_drake.blocks.batch import batch_rows, check_batch_size
from auv_drake.blocks.controller import AdaptiveRnnController
from auv_drake.model.network import (
    PAPER_NUM_OUTPUTS,
    weights_to_vector,
)
from auv_drake.model.vehicle import VehicleConfig

#: The discrete state groups, in declaration order (the first four are control_step's state
#: arguments, in its order).
_GROUPS = ("weights", "hidden_memory", "output_memory", "error_integral",
           "generalized_force", "unknown_dynamics_estimate", "sliding_variable")


class BatchAdaptiveRnnController(LeafSystem):
    """N model-inverse controllers with adaptive recurrent networks, sharing gains and sampling.

    The control law is ``AdaptiveRnnController.control_step`` (Eq. 26-29; see that class for
    the equations, update order and events) of one controller built from ``vehicle`` and
    ``params_list[0]``, called on the (N, k) inputs and states. Per vehicle only the seed of the
    initial weights differs (``params_list``: one config per vehicle, equal but for ``seed``).

    Input ports (vehicles stacked):
      measured_pose (3 N), world_velocity_estimate (3 N), reference (9 N): as the single one.
      active (N): 1 to run, 0 to hold every state of the vehicle (a frozen vehicle).

    Output ports (held discrete state, no feedthrough): generalized_force (3 N; with a
    ``command_filter_time_constant`` the filter's output, ``AdaptiveRnnController.
    filtered_command``, as the single one), unknown_dynamics_estimate (3 N),
    sliding_variable (3 N).

    Discrete state groups: weights (69 N for 6 hidden units; vehicle i's flat weight vector at
    rows i), hidden_memory (n_h N), output_memory (3 N), error_integral (3 N), and the three held
    outputs (3 N each).
    """

    def __init__(self, vehicle: VehicleConfig, params_list):
        super().__init__()
        params_list = list(params_list)
        self.batch_size = N = check_batch_size(len(params_list))
        first = params_list[0]
        for index, params in enumerate(params_list):
            if dataclasses.replace(params, seed=first.seed) != first:
                raise ValueError(f"BatchAdaptiveRnnController: vehicle {index}'s controller "
                                 f"config differs from vehicle 0's in more than its seed")
        self.controller = AdaptiveRnnController(vehicle, first)  # the equations
        self.period = first.period
        num_hidden = first.num_hidden
        initial_weights = np.concatenate([weights_to_vector(params.initial_weights())
                                          for params in params_list])
        sizes = {"weights": initial_weights.size // N, "hidden_memory": num_hidden,
                 "output_memory": PAPER_NUM_OUTPUTS}
        self.measured_pose_input_port = self.DeclareVectorInputPort("measured_pose", 3 * N)
        self.world_velocity_estimate_input_port = self.DeclareVectorInputPort(
            "world_velocity_estimate", 3 * N)
        self.reference_input_port = self.DeclareVectorInputPort("reference", 9 * N)
        self.active_input_port = self.DeclareVectorInputPort("active", N)
        self._indices = {}
        for name in _GROUPS:
            initial = initial_weights if name == "weights" else np.zeros(N * sizes.get(name, 3))
            self._indices[name] = self.DeclareDiscreteState(initial)
        for name in ("generalized_force", "unknown_dynamics_estimate", "sliding_variable"):
            setattr(self, f"{name}_output_port",
                    self.DeclareStateOutputPort(name, self._indices[name]))
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize_held_outputs)
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=self.period, offset_sec=0.0,
                                                update=self._sample)

    def state_group(self, context, name) -> np.ndarray:
        """Discrete state group ``name`` (one of the class docstring's) as (N, k), a copy."""
        return self._state_view(context, name).copy()

    def _state_view(self, context, name) -> np.ndarray:
        """Group ``name`` as a read-only (N, k) view of ``context`` (no copy; for this call)."""
        return batch_rows(context.get_discrete_state(self._indices[name]).get_value(),
                          self.batch_size)

    def _step(self, context):
        N = self.batch_size
        return self.controller.control_step(
            batch_rows(self.measured_pose_input_port.Eval(context), N),
            batch_rows(self.world_velocity_estimate_input_port.Eval(context), N),
            batch_rows(self.reference_input_port.Eval(context), N),
            *(self._state_view(context, name) for name in _GROUPS[:4]))

    def _write(self, context, discrete_state, values):
        """Write {group: (N, k)} into ``discrete_state``, holding the frozen vehicles' rows."""
        active = self.active_input_port.Eval(context) > 0.5
        for name, value in values.items():
            if not active.all():
                value = np.where(active[:, None], value, self._state_view(context, name))
            discrete_state.set_value(self._indices[name], value.ravel())

    def _held_outputs(self, step):
        return {"generalized_force": step.generalized_force,
                "unknown_dynamics_estimate": step.unknown_dynamics_estimate,
                "sliding_variable": step.sliding_variable}

    def _initialize_held_outputs(self, context, discrete_state):
        self._write(context, discrete_state, self._held_outputs(self._step(context)))
        return EventStatus.Succeeded()

    def _sample(self, context, discrete_state):
        step = self._step(context)
        values = self._held_outputs(step)
        if self.controller.has_command_filter:  # the held output is the filter's state
            values["generalized_force"] = self.controller.filtered_command(
                self._state_view(context, "generalized_force"), step.generalized_force)
        values.update(weights=step.next_weight_vector, hidden_memory=step.hidden_output,
                      output_memory=step.network_output,
                      error_integral=step.next_error_integral)
        self._write(context, discrete_state, values)
        return EventStatus.Succeeded()
