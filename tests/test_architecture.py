"""The import graph: packages mirror the diagram, arrows only go down the layers, no cycles, and
``hw_ur5_rtde`` stands alone. Read from the source (every import, also those inside functions),
so nothing needs importing."""

import ast
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# Each unit of drake_crack (a top-level module or a package) and its layer; an import must go to
# a lower layer. The README's order: scenario → structures/station → vision/planning/motion/
# tactile → pipeline → evaluation → cli, with the units inside a layer in the order they use each
# other (planning reads the vision's segmentation; tactile the touch log and the plan).
LAYER = {"errors": 0, "paths": 0, "sweep": 1, "typed_yaml": 1, "skeleton": 1, "regions": 2,
         "scenario": 2, "geometry": 3, "structures": 3, "station": 4, "vision": 5, "planning": 6, "motion": 6, "tactile": 7,
         "pipeline": 8, "evaluation": 9, "cli": 10}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(package: str) -> dict[str, set[str]]:
    """Module → the modules of ``drake_crack`` or ``hw_ur5_rtde`` it imports."""
    graph = defaultdict(set)
    for path in (ROOT / package).rglob("*.py"):
        module = _module_name(path)
        graph[module]
        for node in ast.walk(ast.parse(path.read_text())):
            # ``from a.b import c``: module a.b.c, or the name c of module a.b (resolved below).
            names = ([f"{node.module}.{a.name}" for a in node.names]
                     if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module
                     else [a.name for a in node.names] if isinstance(node, ast.Import) else [])
            graph[module] |= {n for n in names
                              if n.split(".")[0] in ("drake_crack", "hw_ur5_rtde")}
    return graph


def _unit(module: str) -> str:
    return module.split(".")[1]


def test_every_unit_has_a_layer():
    units = {_unit(m) for m in _imports("drake_crack") if m != "drake_crack"}
    assert units == set(LAYER)


def test_imports_only_go_down_the_layers():
    upward = [f"{m} imports {t}" for m, targets in _imports("drake_crack").items()
              for t in targets if t.startswith("drake_crack.") and m != "drake_crack"
              and _unit(t) != _unit(m) and LAYER[_unit(t)] >= LAYER[_unit(m)]]
    assert upward == []


def test_no_module_imports_itself_round_a_cycle():
    graph = {**_imports("drake_crack"), **_imports("hw_ur5_rtde")}

    def resolve(name: str) -> str:
        while name not in graph and "." in name:
            name = name.rsplit(".", 1)[0]
        return name

    edges = {m: {resolve(t) for t in targets} - {m} for m, targets in graph.items()}
    state: dict[str, str] = {}
    cycles = []

    def visit(module: str, path: list[str]) -> None:
        state[module] = "open"
        for target in sorted(edges.get(module, ())):
            if state.get(target) == "open":
                cycles.append(path[path.index(target):] + [target])
            elif target not in state:
                visit(target, path + [target])
        state[module] = "done"

    for module in sorted(edges):
        if module not in state:
            visit(module, [module])
    assert cycles == []


def test_the_hardware_port_imports_nothing_from_drake_crack():
    assert [f"{m} imports {t}" for m, targets in _imports("hw_ur5_rtde").items()
            for t in targets if t.startswith("drake_crack")] == []
