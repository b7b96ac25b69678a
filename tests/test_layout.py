"""The package's house: no module imports, directly or around a circle, one that imports it,
counting the imports inside functions too; every module stands on a floor of
docs/layout.md and imports only from its own floor and the floors beneath it; and
docs/layout.md names every module."""

import ast
import re
from pathlib import Path

import networkx as nx

import pps_drake

ROOT = Path(pps_drake.__file__).parent
LAYOUT = ROOT.parent / "docs" / "layout.md"

# The floors of docs/layout.md: each floor's modules (a name covers the modules under it;
# pps_drake itself, its __init__, is the command's) and the floors it stands on directly.
# The workcell and the agent's side stand apart: the agent's floors never reach the
# workcell, the workcell never reaches the agent; the graph builder and the experiments
# bring the two together.
FLOORS = {
    "base": ("files processes progress provenance", []),
    "workcell": ("workcell", ["base"]),
    "algorithms": ("perception learning planning", ["base"]),
    "graph": ("graph.pps_graph graph.statistics graph.store", ["algorithms"]),
    "agent": ("agent", ["graph"]),
    "graph building": (
        "graph graph.build graph.checkpoint graph.learning_graph graph.percepts graph.sampling "
        "graph.settings graph.topology graph.workers",
        ["graph", "workcell"],
    ),
    "experiments": ("experiments", ["agent", "graph building"]),
    "report": ("report run_plan", ["experiments"]),
    "reproduce": ("reproduce", ["report"]),
    "command": ("__main__ cli commands", ["reproduce"]),
}


def _module(path: Path) -> str:
    parts = ["pps_drake", *path.relative_to(ROOT).with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> nx.DiGraph:
    """Module -> each pps_drake module it imports (``from pps_drake.x import y`` counts
    ``pps_drake.x.y`` where that is a module, else ``pps_drake.x``)."""
    modules = {_module(p): p for p in ROOT.rglob("*.py")}
    graph = nx.DiGraph()
    graph.add_nodes_from(modules)
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*up, base] if base else up)
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base
                           for a in node.names]  # fmt: skip
            for target in targets:
                while target and target not in modules:
                    target = target.rpartition(".")[0]
                if target and target != name and target != "pps_drake":
                    graph.add_edge(name, target)
    return graph


def floor_of(module: str) -> str | None:
    """The floor whose longest name covers ``module``."""
    if module == "pps_drake":
        return "command"
    name = module.removeprefix("pps_drake.")
    best, floor = -1, None
    for candidate, (names, _) in FLOORS.items():
        for prefix in names.split():
            if (name == prefix or name.startswith(prefix + ".")) and len(prefix) > best:
                best, floor = len(prefix), candidate
    return floor


def floors_beneath(floor: str) -> set[str]:
    """The floors ``floor`` stands on, directly or through others."""
    below = nx.DiGraph([(f, under) for f, (_, stands_on) in FLOORS.items() for under in stands_on])
    below.add_nodes_from(FLOORS)
    return nx.descendants(below, floor)


def test_the_package_has_no_import_cycle():
    graph = import_graph()
    assert graph.number_of_edges() > 50  # the walk found the package's imports
    assert ("pps_drake.cli", "pps_drake.commands.sim") in graph.edges
    cycles = list(nx.simple_cycles(graph))
    assert cycles == [], f"import cycles: {cycles[:5]}"


def test_every_module_stands_on_a_floor():
    homeless = sorted(m for m in import_graph() if floor_of(m) is None)
    assert homeless == [], f"modules on no floor of FLOORS (and docs/layout.md): {homeless}"


def test_no_module_imports_from_a_floor_above_or_beside_its_own():
    graph = import_graph()
    assert ("pps_drake.workcell.workcell", "pps_drake.workcell.break_beam") in graph.edges
    assert ("pps_drake.experiments.world", "pps_drake.workcell.workcell") in graph.edges
    wrong = []
    for a, b in graph.edges:
        here, there = floor_of(a), floor_of(b)
        if there != here and there not in floors_beneath(here):
            wrong.append(f"{a} ({here}) imports {b} ({there})")
    assert wrong == [], "imports that run up or across the floors:\n" + "\n".join(wrong)


def test_the_agent_and_the_workcell_reach_nothing_of_each_other():
    """The agent's seal in the imports: nothing the agent's System imports, directly or
    through others, is the workcell's, and the workcell imports nothing of the agent."""
    graph = import_graph()
    agent = nx.descendants(graph, "pps_drake.agent.system")
    assert "pps_drake.agent.knowledge" in agent
    assert sorted(m for m in agent if m.startswith("pps_drake.workcell")) == []
    workcell = {m for m in graph if m.startswith("pps_drake.workcell")}
    reached = set().union(*(nx.descendants(graph, m) for m in workcell)) - workcell
    assert sorted(reached) == [], "the workcell imports what stands on it"


def test_docs_layout_names_every_module():
    text = LAYOUT.read_text(encoding="utf-8")
    named = set(re.findall(r"^\| `([\w/]+\.py)` \|", text, re.MULTILINE))  # its tables' rows
    modules = {p.relative_to(ROOT).as_posix() for p in ROOT.rglob("*.py")}
    empty = {m for m in modules if m.endswith("__init__.py") and not (ROOT / m).read_text()}
    missing = sorted(modules - empty - named)
    assert missing == [], f"docs/layout.md does not name {missing}"
    gone = sorted(n for n in named if not (ROOT / n).is_file())
    assert gone == [], f"docs/layout.md names modules that do not exist: {gone}"


MOST_LINES = 450  # a module longer than this does more than one thing (docs/layout.md)


def test_no_module_is_longer_than_most_lines():
    long = {
        p.relative_to(ROOT).as_posix(): n
        for p in ROOT.rglob("*.py")
        if (n := len(p.read_text().splitlines())) > MOST_LINES
    }
    assert long == {}, f"modules over {MOST_LINES} lines: {long}"
