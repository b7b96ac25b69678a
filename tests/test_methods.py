"""The grasp methods are named once, in ``agent.methods``: the command line, the results, the
report and the docs offer no method the registry does not have, and no module lists them
again."""

import argparse
import ast
import re
from pathlib import Path

import pps_drake
from pps_drake.agent.knowledge import LEARNED_BY
from pps_drake.agent.methods import BY_NAME, CHOICES, GRASP_METHODS, METHODS

ROOT = Path(pps_drake.__file__).parent


def _method_choices() -> list[str]:
    from pps_drake.cli import build_parser

    parser = build_parser()
    commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    experiment = commands.choices["experiment"]
    names = next(a for a in experiment._actions if isinstance(a, argparse._SubParsersAction))
    grasp = names.choices["grasp"]
    return list(next(a for a in grasp._actions if a.dest == "method").choices)


def test_the_registry_is_well_formed():
    assert len(set(METHODS)) == len(METHODS) and "all" not in METHODS
    for m in GRASP_METHODS:
        assert m.final_move in ("edge", "jacobian", "servo") and m.summary
        assert (m.departure is None) == (m.paper is not None), m.name  # ours say how
        assert m.departure is None or m.departure.startswith(f"{m.name} (ours): ")
        assert m.needs is None or m.needs in LEARNED_BY
        assert set(m.paper_rates()) == {"reach", "grasp", "palmar_bump"}


def test_the_cli_offers_the_registry_and_all():
    choices = _method_choices()
    assert choices == list(CHOICES)
    assert sorted(choices) == sorted([*METHODS, "all"]) and choices[-1] == "all"


def test_results_and_report_know_only_registry_methods():
    from pps_drake.agent.grasp import SERVOING
    from pps_drake.experiments.grasp import PAPER
    from pps_drake.experiments.grasp_outcomes import PLANNED_FINAL
    from pps_drake.report.captions import DEPARTURES

    experiments = {"grasp-reach", "grasp-wrist"}
    assert set(PAPER) - experiments == set(METHODS)
    assert all(PAPER[m.name] == m.paper_rates() for m in GRASP_METHODS)
    assert sorted((*SERVOING, *PLANNED_FINAL)) == sorted(METHODS)
    # Each "NAME (ours): ..." line of the report is a registry method's, and each of ours
    # has its line.
    named = [re.match(r"([\w-]+) \(ours\): ", d) for d in DEPARTURES]
    assert {n[1] for n in named if n} == {m.name for m in GRASP_METHODS if m.ours}
    assert [d for d in DEPARTURES if d.split(" (ours)")[0] in BY_NAME] == [
        m.departure for m in GRASP_METHODS if m.departure
    ]


def test_the_docs_list_the_cli_choices():
    grasp = (ROOT.parent / "docs" / "grasp.md").read_text()
    listed = re.search(r"--method\s+([\w|-]+)", grasp)
    assert listed and listed[1].split("|") == list(CHOICES)


def test_no_module_lists_the_methods_again():
    """A tuple, list, set or dict of two or more method names in the package, tools/ or
    benchmarks/ outside ``agent.methods`` is a second registry: derive it from
    ``GRASP_METHODS`` instead."""
    names = set(METHODS)
    found = []
    paths = [
        p
        for d in (ROOT, ROOT.parent / "tools", ROOT.parent / "benchmarks")
        for p in d.rglob("*.py")
    ]
    for path in paths:
        if path == ROOT / "agent" / "methods.py":
            continue
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            items = {
                ast.Tuple: lambda n: n.elts,
                ast.List: lambda n: n.elts,
                ast.Set: lambda n: n.elts,
                ast.Dict: lambda n: n.keys,
            }.get(type(node), lambda n: [])(node)
            hits = [i.value for i in items if isinstance(i, ast.Constant) and i.value in names]
            if len(hits) >= 2:
                found.append(f"{path.relative_to(ROOT.parent)}:{node.lineno} {hits}")
    assert found == []
