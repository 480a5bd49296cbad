"""A block's equations traced into Drake's C++ ``SymbolicVectorSystem``.

The plant, observer, hedge, allocation, paths and fault injector are scalar-convertible: built
for T = Expression and evaluated on symbolic state, inputs and (for a time-dependent block)
time, they return their dynamics and outputs as ``pydrake.symbolic.Expression``s, from the same
equations the Python blocks run. ``trace_block`` collects those expressions;
``to_symbolic_vector_system`` puts them in one ``SymbolicVectorSystem`` inside a Diagram that has
the block's port names (a ``Multiplexer`` in front, a ``Demultiplexer`` behind), so a simulator
evaluates the block in C++ without calling Python. It drops in through
``build_closed_loop(..., block_replacements={"observer": to_symbolic_vector_system})``.

``Scenario.block_implementation = "symbolic"`` (the default) has ``diagram.build_closed_loop``
trace the plant, observer, hedge, allocation, path and fault injector this way.

What it buys (``python diagrams/benchmark.py --only run``, README "Performance"): Drake evaluates
an Expression by walking its tree with a variable lookup per leaf, so a traced block costs
~2.5-4 us per evaluation against ~3.5-7 us for its Python form; with every continuous-time block
traced no derivative evaluation enters Python, and the 60 s paper run takes 1.12 s instead of
1.56 s, with the same numbers to rounding.

Limits, checked:
- Vector ports only; no discrete or abstract state (the current's held noise, the sampled
  controller and sensors cannot be traced).
- A zero default continuous state (a ``SymbolicVectorSystem`` always starts at zero).
- Events are not traced: a block's timed events must be passed again (``timed_events``; the
  closed loop passes the fault injector's switching times, so steps still end on every jump).
- Every output is computed together, whenever any one is needed; and feedthrough is per block,
  not per port pair: if any traced output reads an input, Drake sees every input feed every
  output (the Multiplexer and Demultiplexer hide which). That is conservative: it can report an
  algebraic loop that is not there, never change a value. Trace only the outputs you read.
- Drake (1.51) cannot put a stateless ``SymbolicVectorSystem`` in a continuous-time diagram: its
  ``DoCalcTimeDerivatives`` demands a non-empty dynamics vector
  (``systems/primitives/symbolic_vector_system.cc``). A traced stateless block therefore carries
  one placeholder continuous state, named ``placeholder``, with zero derivative (it never changes
  and never limits a step).
"""

import dataclasses
from typing import List

import numpy as np
from pydrake.symbolic import Expression, MakeVectorContinuousVariable, MakeVectorVariable, Variable
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem, PortDataType
from pydrake.systems.primitives import Demultiplexer, Multiplexer, SymbolicVectorSystem


@dataclasses.dataclass
class TracedBlock:
    """A block's equations as Expressions (see ``trace_block``).

    ``time``: the time variable; ``state`` (n,) the continuous-state variables; ``inputs`` one
    array of variables per input port (named after the port); ``dynamics`` (n,) x_dot;
    ``outputs`` one array of Expressions per output port; ``input_names`` / ``output_names`` the
    port names in port order.
    """

    name: str
    time: Variable
    state: np.ndarray
    inputs: List[np.ndarray]
    dynamics: np.ndarray
    outputs: List[np.ndarray]
    input_names: List[str]
    output_names: List[str]


def trace_block(block, time_dependent: bool = False, output_names=None) -> TracedBlock:
    """Evaluate ``block`` (a scalar-convertible LeafSystem) on symbolic state and inputs.

    ``time_dependent``: give the context a symbolic time (for sources and schedules such as a
    path or the fault injector); otherwise time is left at its numeric default and any use of it
    shows up as a constant. ``output_names``: trace only these output ports (None: all), so that
    an output nobody reads is never computed. Raises ValueError naming the block if it has a
    non-vector port, discrete or abstract state, a nonzero default continuous state, or no output
    port of a requested name.
    """
    name = block.get_name() or type(block).__name__
    all_output_names = [block.get_output_port(i).get_name()
                        for i in range(block.num_output_ports())]
    output_names = list(all_output_names if output_names is None else output_names)
    for output_name in output_names:
        if output_name not in all_output_names:
            raise ValueError(f"trace_block({name}): no output port {output_name!r} (it has "
                             f"{all_output_names})")
    for kind, count, get_port in (("input", block.num_input_ports(), block.get_input_port),
                                  ("output", block.num_output_ports(), block.get_output_port)):
        for i in range(count):
            if get_port(i).get_data_type() != PortDataType.kVectorValued:
                raise ValueError(f"trace_block({name}): {kind} port {get_port(i).get_name()!r} "
                                 f"is not vector-valued")
    default_context = block.CreateDefaultContext()
    if default_context.num_discrete_state_groups() or default_context.num_abstract_states():
        raise ValueError(f"trace_block({name}): the block has discrete or abstract state, which "
                         f"a SymbolicVectorSystem of continuous time cannot hold")
    default_state = default_context.get_continuous_state_vector().CopyToVector()
    if np.any(default_state != 0.0):
        raise ValueError(f"trace_block({name}): the default continuous state {default_state} is "
                         f"not zero (a SymbolicVectorSystem starts at zero)")
    # Drake's NaN-boxed Expressions raise numpy's "invalid" flag in object-array arithmetic
    # (drake#17898): a spurious warning while tracing, silenced here only.
    with np.errstate(invalid="ignore"):
        return _trace(block, name, time_dependent, output_names)


def _trace(block, name, time_dependent, output_names) -> TracedBlock:
    symbolic = block.ToSymbolic()
    context = symbolic.CreateDefaultContext()
    time = Variable("t")
    if time_dependent:
        context.SetTime(Expression(time))
    state = MakeVectorContinuousVariable(context.num_continuous_states(), "x")
    if len(state):
        context.SetContinuousState(state)
    inputs, input_names = [], []
    for i in range(symbolic.num_input_ports()):
        port = symbolic.get_input_port(i)
        variables = MakeVectorVariable(port.size(), port.get_name())
        port.FixValue(context, variables)
        inputs.append(variables)
        input_names.append(port.get_name())
    dynamics = (symbolic.EvalTimeDerivatives(context).CopyToVector() if len(state)
                else np.array([], dtype=object))
    outputs = [symbolic.GetOutputPort(output_name).Eval(context) for output_name in output_names]
    return TracedBlock(name=name, time=time, state=state, inputs=inputs, dynamics=dynamics,
                       outputs=outputs, input_names=input_names, output_names=output_names)


class StepBoundaries(LeafSystem):
    """No ports, no state: no-op periodic publish events at ``(offset, period)`` times, so that a
    simulator ends a step on each (what a traced block's own events did)."""

    def __init__(self, timed_events):
        super().__init__()
        for offset, period in timed_events:
            self.DeclarePeriodicPublishEvent(period_sec=period, offset_sec=offset,
                                             publish=self._end_step_here)

    def _end_step_here(self, context):
        pass


class SymbolicBlock(Diagram):
    """A traced block as a Diagram: ``Multiplexer`` -> ``SymbolicVectorSystem`` ->
    ``Demultiplexer``, with the traced block's input and output port names.

    ``traced``: the ``TracedBlock``; ``timed_events``: ``(offset, period)`` pairs at which steps
    must end (a ``StepBoundaries`` inside; none by default). ``symbolic_vector_system``: the C++
    system inside. The continuous state is the traced block's (plus the zero-derivative
    ``placeholder`` state if it has none; see the module docstring).
    """

    def __init__(self, traced: TracedBlock, timed_events=()):
        super().__init__()
        self.traced = traced
        state, dynamics = traced.state, traced.dynamics
        if not len(state):
            state = MakeVectorContinuousVariable(1, "placeholder")
            dynamics = np.array([Expression(0.0)])
        arguments = dict(time=traced.time, state=state, dynamics=dynamics,
                         output=np.concatenate(traced.outputs))
        if traced.inputs:
            arguments["input"] = np.concatenate(traced.inputs)
        builder = DiagramBuilder()
        self.symbolic_vector_system = builder.AddNamedSystem(
            "symbolic_vector_system", SymbolicVectorSystem(**arguments))
        if traced.inputs:
            combine = builder.AddNamedSystem(
                "inputs", Multiplexer([len(variables) for variables in traced.inputs]))
            builder.Connect(combine.get_output_port(),
                            self.symbolic_vector_system.get_input_port())
            for i, input_name in enumerate(traced.input_names):
                builder.ExportInput(combine.get_input_port(i), input_name)
        split = builder.AddNamedSystem(
            "outputs", Demultiplexer([len(expressions) for expressions in traced.outputs]))
        builder.Connect(self.symbolic_vector_system.get_output_port(), split.get_input_port())
        for i, output_name in enumerate(traced.output_names):
            builder.ExportOutput(split.get_output_port(i), output_name)
        if timed_events:
            builder.AddNamedSystem("step_boundaries", StepBoundaries(timed_events))
        builder.BuildInto(self)
        self.set_name(traced.name)


def to_symbolic_vector_system(block, time_dependent: bool = False, output_names=None,
                              timed_events=()) -> SymbolicBlock:
    """``block`` traced (``trace_block``) and rebuilt around one ``SymbolicVectorSystem``
    (``SymbolicBlock``, with ``timed_events``)."""
    return SymbolicBlock(trace_block(block, time_dependent=time_dependent,
                                     output_names=output_names), timed_events=timed_events)
