"""The package's house: no module imports, directly or around a circle, one that imports it,
counting the imports inside functions too."""

import ast
from pathlib import Path

import networkx as nx

import pps_drake

ROOT = Path(pps_drake.__file__).parent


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


def test_the_package_has_no_import_cycle():
    graph = import_graph()
    assert graph.number_of_edges() > 50  # the walk found the package's imports
    assert ("pps_drake.cli", "pps_drake.commands.sim") in graph.edges
    cycles = list(nx.simple_cycles(graph))
    assert cycles == [], f"import cycles: {cycles[:5]}"
