"""Helpers shared by the block tests: evaluate one system at one point, read its feedthrough.

Plain functions, imported by the test modules with ``from conftest import ...`` (pytest puts
this folder on ``sys.path``). They work for any scalar type (double, AutoDiffXd, Expression) and
for ``SymbolicBlock`` (whose state lives in the traced subsystem's context).
"""

import itertools
import subprocess
import sys

import numpy as np


def _input_port(system, port):
    return system.GetInputPort(port) if isinstance(port, str) else system.get_input_port(port)


def fix_inputs(system, context, inputs):
    """Fix input ports of ``system`` in ``context``.

    ``inputs`` is a ``{port name: value}`` mapping or a sequence of values by port index.
    """
    items = inputs.items() if isinstance(inputs, dict) else enumerate(inputs)
    for port, value in items:
        _input_port(system, port).FixValue(context, value)


def state_context(system, context):
    """The context that holds ``system``'s continuous state (a ``SymbolicBlock`` keeps it in its
    traced subsystem)."""
    return system.state_context(context) if hasattr(system, "state_context") else context


def fixed_input_context(system, inputs=(), *, state=None, time=None):
    """A default context of ``system`` at ``time`` with continuous ``state`` and fixed ``inputs``
    (see ``fix_inputs``); ``None`` leaves the default."""
    context = system.CreateDefaultContext()
    if time is not None:
        context.SetTime(time)
    if state is not None:
        state_context(system, context).SetContinuousState(state)
    fix_inputs(system, context, inputs)
    return context


def output_values(system, context, names=None):
    """``{output name: value}`` for ``names`` (default: every output port)."""
    if names is None:
        names = [system.get_output_port(i).get_name() for i in range(system.num_output_ports())]
    return {name: system.GetOutputPort(name).Eval(context) for name in names}


def evaluate(system, inputs=(), *, state=None, time=None):
    """``(time derivatives or None, {output name: value})`` of ``system`` at one point.

    The derivatives are computed when ``state`` is given.
    """
    context = fixed_input_context(system, inputs, state=state, time=time)
    derivatives = (system.EvalTimeDerivatives(context).CopyToVector()
                   if state is not None else None)
    return derivatives, output_values(system, context)


def feedthrough(system, input_name, output_name):
    """Whether ``system``'s output ``output_name`` depends directly on its input ``input_name``."""
    return system.HasDirectFeedthrough(system.GetInputPort(input_name).get_index(),
                                       system.GetOutputPort(output_name).get_index())


def enumerate_active_sets(Q, b, lower, upper):
    """The minimiser by brute force: every assignment of each variable to its lower bound, its
    upper bound or free (3^n), the free ones solved exactly, the best feasible point kept."""
    n = len(b)
    best, best_cost = None, np.inf
    for assignment in itertools.product((0, 1, 2), repeat=n):
        x = np.where(np.array(assignment) == 0, lower, upper).astype(float)
        free = np.array(assignment) == 2
        if free.any():
            fixed = ~free
            x[free] = np.linalg.solve(Q[np.ix_(free, free)],
                                      -(b[free] + Q[np.ix_(free, fixed)] @ x[fixed]))
        if np.all(x >= lower - 1e-9) and np.all(x <= upper + 1e-9):
            cost = 0.5 * x @ Q @ x + b @ x
            if cost < best_cost:
                best, best_cost = x, cost
    return best


def python_output(code, timeout=600, **run_options):
    """The standard output of ``code`` run by this Python in a fresh process (asserting it exits
    0, with the end of its error output otherwise); ``run_options``: subprocess.run's (cwd,
    env)."""
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            timeout=timeout, **run_options)
    assert result.returncode == 0, result.stderr[-3000:]
    return result.stdout
