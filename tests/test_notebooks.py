"""The notebooks run top to bottom."""

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


QUICK = {"01_workcell.ipynb"}  # the others take 25-95 s each on 2 cores: marked slow
CASES = [
    pytest.param(path, id=path.name, marks=() if path.name in QUICK else pytest.mark.slow)
    for path in NOTEBOOKS
]


@pytest.mark.parametrize("path", CASES)
def test_notebook_executes(path, tmp_path):
    notebook = nbformat.read(path, as_version=4)
    NotebookClient(
        notebook,
        timeout=300,
        kernel_name="python3",
        resources={"metadata": {"path": str(tmp_path)}},
    ).execute()


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_is_stored_with_its_outputs_and_run_time(path):
    """Each notebook is kept as it ran (a reader sees its figures without running it), says
    how long it runs, and works in a folder of its own rather than beside itself."""
    import re

    notebook = nbformat.read(path, as_version=4)
    code = [c for c in notebook.cells if c.cell_type == "code"]
    assert all(c.get("execution_count") for c in code), "a cell was not run"
    images = [o for c in code for o in c.outputs if "image/png" in o.get("data", {})]
    assert images, "no figure stored"
    assert not [o for c in code for o in c.outputs if o.get("output_type") == "error"]
    assert re.search(r"runs in about \d+(\.\d)? (s|min) on 2 cores", notebook.cells[0].source)
    assert "tempfile.mkdtemp" in code[0].source and "os.chdir" in code[0].source
