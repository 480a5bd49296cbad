"""The package's modules import each other one way only: the graph of package-internal imports
(module level and inside functions alike) has no cycle."""

import ast
import importlib
import pkgutil

import auv_drake

PACKAGE = "auv_drake"


def package_modules():
    """Name -> source file of every module of the package (each one imported, so that a module
    that fails to import fails here)."""
    modules = {}
    for info in pkgutil.walk_packages(auv_drake.__path__, PACKAGE + "."):
        module = importlib.import_module(info.name)
        modules[info.name] = module.__file__
    modules[PACKAGE] = auv_drake.__file__
    return modules


def _is_package(name, modules):
    return modules[name].endswith("__init__.py")


def _resolve(target, modules):
    """The package module ``target`` names, or its nearest enclosing package module, or None."""
    while target and target not in modules:
        target = target.rpartition(".")[0]
    return target or None


def imported_modules(name, modules):
    """Package modules that module ``name`` imports anywhere in its source (``from P import X``
    counts as an import of P.X when X is a module, else of P)."""
    with open(modules[name], encoding="utf-8") as handle:
        tree = ast.parse(handle.read(), filename=modules[name])
    here = name if _is_package(name, modules) else name.rpartition(".")[0]
    targets = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = here.rsplit(".", node.level - 1)[0] if node.level > 1 else here
                base = f"{parent}.{base}" if base else parent
            for alias in node.names:
                full = f"{base}.{alias.name}"
                targets.add(full if full in modules else base)
    resolved = {_resolve(target, modules) for target in targets
                if target == PACKAGE or target.startswith(PACKAGE + ".")}
    return sorted(target for target in resolved if target and target != name)


def import_graph():
    modules = package_modules()
    return {name: imported_modules(name, modules) for name in sorted(modules)}


def find_cycles(graph):
    """The cycles of ``graph``, one per strongly connected component of more than one module
    (Tarjan), each as a closed path ``[a, b, ..., a]``."""
    index, low, on_stack, stack, components = {}, {}, set(), [], []

    def connect(node):
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for successor in graph.get(node, ()):
            if successor not in index:
                connect(successor)
                low[node] = min(low[node], low[successor])
            elif successor in on_stack:
                low[node] = min(low[node], index[successor])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                components.append(set(component))

    for node in sorted(graph):
        if node not in index:
            connect(node)

    cycles = []
    for component in components:
        # A shortest path inside the component from its first member back to itself.
        start = min(component)
        previous, frontier = {start: None}, [start]
        found = None
        while frontier and found is None:
            next_frontier = []
            for node in frontier:
                for successor in graph[node]:
                    if successor == start:
                        found = node
                        break
                    if successor in component and successor not in previous:
                        previous[successor] = node
                        next_frontier.append(successor)
                if found is not None:
                    break
            frontier = next_frontier
        path = [start]
        node = found
        while node is not None and node != start:
            path.append(node)
            node = previous[node]
        cycles.append([start] + path[1:][::-1] + [start])
    return cycles


def test_find_cycles_on_known_graphs():
    assert find_cycles({"a": ["b"], "b": ["c"], "c": []}) == []
    assert find_cycles({"a": ["b"], "b": ["c"], "c": ["a"], "d": ["a"]}) == [["a", "b", "c", "a"]]
    two = find_cycles({"a": ["b"], "b": ["a"], "c": ["d"], "d": ["c", "a"]})
    assert sorted(map(tuple, two)) == [("a", "b", "a"), ("c", "d", "c")]


def test_imported_modules_sees_imports_inside_functions():
    graph = import_graph()
    # cli imports its sub-commands' modules inside the command functions only.
    assert "auv_drake.simulation.scenario" in graph["auv_drake.cli"]
    assert "auv_drake.viewer.plots" in graph["auv_drake.cli"]
    assert "auv_drake.model.vehicle" in graph["auv_drake.viewer.geometry"]


def test_the_package_import_graph_is_acyclic():
    graph = import_graph()
    cycles = find_cycles(graph)
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(cycle) for cycle in cycles)


#: What each floor of the package may import besides itself (the layout of the README). The CLI on
#: top may import anything; its sub-command pieces (auv_drake.commands) anything but the CLI.
FLOOR_IMPORTS = {
    "auv_drake.model": (),
    "auv_drake.blocks": ("auv_drake.model",),
    "auv_drake.simulation": ("auv_drake.model", "auv_drake.blocks"),
    "auv_drake.viewer": ("auv_drake.model", "auv_drake.simulation.logs"),
    "auv_drake.campaigns": ("auv_drake.model", "auv_drake.blocks", "auv_drake.simulation"),
    "auv_drake.reporting": ("auv_drake.model", "auv_drake.simulation", "auv_drake.viewer"),
    "auv_drake.commands": ("auv_drake.model", "auv_drake.blocks", "auv_drake.simulation",
                           "auv_drake.viewer", "auv_drake.campaigns", "auv_drake.reporting"),
    # The studies behind diagrams/: any floor, and the CLI (a benchmark times `auv-drake sweep`).
    "auv_drake.studies": ("auv_drake.model", "auv_drake.blocks", "auv_drake.simulation",
                          "auv_drake.viewer", "auv_drake.campaigns", "auv_drake.reporting",
                          "auv_drake.commands", "auv_drake.cli"),
}


def test_each_floor_imports_only_the_floors_below_it():
    graph = import_graph()
    assert set(FLOOR_IMPORTS) | {"auv_drake", "auv_drake.cli"} >= {
        name if name.count(".") < 1 else ".".join(name.split(".")[:2]) for name in graph}
    for name, targets in graph.items():
        floor = next((f for f in FLOOR_IMPORTS if name == f or name.startswith(f + ".")), None)
        if floor is None:
            continue
        allowed = (floor,) + FLOOR_IMPORTS[floor]
        outside = [t for t in targets
                   if not any(t == a or t.startswith(a + ".") for a in allowed)]
        assert not outside, f"{name} ({floor}) imports {outside}"


def test_the_model_builds_no_drake_system_and_parses_no_command_line():
    modules = package_modules()
    for name, path in modules.items():
        if name.startswith("auv_drake.model"):
            with open(path, encoding="utf-8") as handle:
                source = handle.read()
            assert "pydrake.systems" not in source and "argparse" not in source, name


def test_the_viewer_imports_only_the_model_the_logs_and_itself():
    graph = import_graph()
    # The model (auv_drake.model.vehicle today, the model subpackage later) and the logs.
    allowed = ("auv_drake.model.vehicle", "auv_drake.model", "auv_drake.simulation.logs")
    for name, targets in graph.items():
        if name.startswith("auv_drake.viewer"):
            outside = [t for t in targets
                       if not t.startswith(("auv_drake.viewer",) + allowed)]
            assert not outside, f"{name} imports {outside}"


#: The most lines a module of the package may have (a longer one is split by what it does).
MAX_MODULE_LINES = 700


def test_no_module_is_longer_than_the_bound():
    lengths = {}
    for name, path in package_modules().items():
        with open(path, encoding="utf-8") as handle:
            lengths[name] = sum(1 for _ in handle)
    assert lengths and not {name: n for name, n in lengths.items() if n > MAX_MODULE_LINES}
