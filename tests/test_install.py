"""The package as a user installs it: a wheel built from the source tree, not the checkout.

An editable install reads every file from the checkout, so it cannot tell whether the wheel
carries the package's data. These tests build the wheel from a copy of the tree, check that
it carries every file the package reads, and run the commands from the installed copy in
another folder.
"""

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "pps_drake"
NOT_SHIPPED = {"__pycache__"}


def _package_files() -> set[str]:
    """Every file of the package in the source tree, as its path inside a wheel."""
    return {
        path.relative_to(ROOT).as_posix()
        for path in PACKAGE.rglob("*")
        if path.is_file() and not NOT_SHIPPED & set(path.parts) and path.suffix != ".pyc"
    }


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The project's wheel, built by pip from a copy of the tree (so nothing is written here)."""
    work = tmp_path_factory.mktemp("wheel")
    source = work / "source"
    ignore = shutil.ignore_patterns(".git", ".venv", "__pycache__", "*.egg-info", "build", "out")
    shutil.copytree(ROOT, source, ignore=ignore)
    built = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(work), str(source)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert built.returncode == 0, built.stderr
    (path,) = work.glob("pps_drake-*.whl")
    return path


def test_the_wheel_carries_every_file_of_the_package(wheel):
    with zipfile.ZipFile(wheel) as archive:
        shipped = {name for name in archive.namelist() if name.startswith("pps_drake/")}
    missing = sorted(_package_files() - shipped)
    assert not missing, f"{wheel.name} lacks {missing}: add them to pyproject.toml's package-data"


@pytest.mark.slow
def test_installed_wheel_builds_a_graph_and_runs_an_experiment_elsewhere(wheel, tmp_path):
    """The README's first steps from the installed wheel, in a folder beside no checkout."""
    site = tmp_path / "site"
    install = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site), wheel],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert install.returncode == 0, install.stderr
    work = tmp_path / "user"
    work.mkdir()
    env = {**os.environ, "PYTHONPATH": str(site)}

    def run(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-m", "pps_drake.cli", "-q", *args],
            cwd=work,
            env=env,
            capture_output=True,
            text=True,
            timeout=900,
        )

    where = subprocess.run(
        [sys.executable, "-c", "import pps_drake; print(pps_drake.__file__)"],
        cwd=work,
        env=env,
        capture_output=True,
        text=True,
    )
    assert Path(where.stdout.strip()).is_relative_to(site), where.stdout + where.stderr

    built = run("build-graph", "--scenario", "reach", "--kind", "learning", "--out", "g.h5")
    assert built.returncode == 0, built.stderr
    babble = run(
        "experiment", "babble", "--graph", "g.h5", "--agent", "agent.json",
        "--trials", "3", "--seed", "1", "--out", "babble",
    )  # fmt: skip
    assert babble.returncode == 0, babble.stderr
    results = json.loads((work / "babble" / "results.json").read_text())
    assert results["trials"] == 3, results.keys()
