"""docs/python.md: every ```python block runs as it stands, with real Drake, in a folder that
holds the files the page says it reads (``out/learning.h5``, ``out/agent.json`` and
``out/babble/results.json`` as the README's quick start leaves them; ``out/grasp.h5`` and
``out/grasp.json`` for the grasp trial), and the names it imports are ``pps_drake``'s own."""

import ast
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import pps_drake

pytestmark = pytest.mark.slow  # the page's inputs made by real commands: about 40 s

DOC = Path(__file__).parents[1] / "docs" / "python.md"


def snippets() -> list[tuple[str, str]]:
    """(the section's heading, the code) of every python block of the page, in order."""
    found, heading, code = [], "", None
    for line in DOC.read_text().splitlines(keepends=True):
        if code is not None:
            if line.startswith("```"):
                found.append((heading, "".join(code)))
                code = None
            else:
                code.append(line)
        elif line.startswith("```python"):
            code = []
        elif line.startswith("## "):
            heading = line[3:].strip()
    return found


SNIPPETS = snippets()


def _cli(*args, cwd):
    result = subprocess.run(
        [sys.executable, "-m", "pps_drake.cli", "-q", *args],
        cwd=cwd, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    return result


def _grasp_chain(path: Path) -> None:
    """A three-node grasp graph (home, above a block's place, down at it), rendered as a
    build renders its nodes: a grasp graph whose trials plan, in seconds (a sampled one
    takes minutes; docs/grasp.md)."""
    from helpers import save_grasp_chain

    save_grasp_chain(pps_drake.LoadScenario("grasp"), path)  # its objects stay in the file


@pytest.fixture(scope="module")
def folder(learning_graph_file, tmp_path_factory):
    """The page's working folder, its inputs made by the real commands: the session's
    Learning Graph, a babble of 16 moves (seed 5: it learns every camera's threshold) for
    the agent file and results.json, and a grasp practice of one trial for the grasp agent."""
    work = tmp_path_factory.mktemp("python_docs")
    out = work / "out"
    out.mkdir()
    shutil.copy(learning_graph_file, out / "learning.h5")
    _cli(
        "experiment", "babble", "--graph", "out/learning.h5", "--agent", "out/agent.json",
        "--trials", "16", "--seed", "5", "--out", "out/babble", cwd=work,
    )  # fmt: skip
    _grasp_chain(out / "grasp.h5")
    _cli(
        "experiment", "grasp-reach", "--graph", "out/grasp.h5", "--agent", "out/grasp.json",
        "--trials", "1", "--workers", "1", "--seed", "3", "--out", "out/grasp-practice",
        cwd=work,
    )  # fmt: skip
    yield work
    from pps_drake.experiments.world import drop_trial_world

    drop_trial_world()  # the trials' world, kept for reuse, goes with the folder


def test_the_page_has_a_snippet_for_each_of_its_sections():
    headings = [h for h, _ in SNIPPETS]
    assert len(SNIPPETS) == 5
    assert headings[0].startswith("The workcell") and headings[-1].startswith("An experiment")


def test_the_page_imports_only_what_the_package_exports_and_the_package_loads_no_drake():
    imported = set()
    for _, code in SNIPPETS:
        for node in ast.walk(ast.parse(code)):
            if isinstance(node, ast.ImportFrom) and node.module == "pps_drake":
                imported |= {a.name for a in node.names}
    assert imported and imported <= set(pps_drake.__all__)
    assert set(pps_drake._EXPORTS) <= set(dir(pps_drake))
    # The exports are imported when first asked for: `import pps_drake` stays light.
    probe = "import sys, pps_drake; print(any(m.startswith('pydrake') for m in sys.modules))"
    result = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert result.stdout.strip() == "False", result.stderr
    with pytest.raises(AttributeError, match="no attribute 'not_a_name'"):
        pps_drake.not_a_name  # noqa: B018


IDS = [
    f"{k}-" + re.sub(r"\W+", "-", h.split(":")[0].lower()).strip("-")
    for k, (h, _) in enumerate(SNIPPETS)
]


@pytest.mark.parametrize("k", range(len(SNIPPETS)), ids=IDS)
def test_a_snippet_runs_as_it_stands(k, folder, monkeypatch, capsys):
    heading, code = SNIPPETS[k]
    monkeypatch.chdir(folder)
    names = {"__name__": "__main__"}
    exec(compile(code, f"{DOC.name} snippet {k} ({heading})", "exec"), names)
    printed = capsys.readouterr().out
    assert printed.strip(), "a snippet shows what it did"
    if heading.startswith("The workcell"):
        assert (folder / "camera0.png").stat().st_size > 0
        assert names["q"][0] == pytest.approx(names["goal"][0], abs=0.01)  # turned in 1 s
    elif heading.startswith("A PPS Graph"):
        assert names["plan"].trajectory and "reach: n1 -> n" in printed
    elif "record" in names:  # the grasp trial: the chain graph's trials plan
        assert names["record"]["plan"] is not None and "planned: True" in printed
    elif heading.startswith("One reach trial"):
        assert re.search(r"^n1 -> n\d: Bump perceived (True|False)", printed, re.M)
    elif heading.startswith("An experiment"):
        results = json.loads((folder / "out/babble/results.json").read_text())
        bump = results["metrics"]["bump"]["ground_truth"]
        assert f"bump: ground truth {bump['count']}/{bump['n']} [" in printed
