"""Which code made a result: the commit and whether the tree had changes beside it, the
package, Drake and Python versions, and the command line. Every results.json and each step
of a ``reproduce`` run's steps.json carries it, so that a reader can check a result against
the code that produced it."""

from __future__ import annotations

import subprocess
import sys
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

CHECKOUT = Path(__file__).resolve().parents[1]  # the source tree, where run from one


def code_state() -> dict:
    """``commit`` (40 hex digits) and ``dirty`` (tracked files changed beside it) of the
    checkout the package runs from; both None for an installed package, which has no
    history beside it."""
    if not (CHECKOUT / ".git").exists() or not (CHECKOUT / "pyproject.toml").is_file():
        return {"commit": None, "dirty": None}

    def git(*args: str) -> str | None:
        try:
            done = subprocess.run(
                ["git", "-C", str(CHECKOUT), *args], capture_output=True, text=True, timeout=30
            )
        except (OSError, subprocess.TimeoutExpired):
            return None
        return done.stdout if done.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    changes = git("status", "--porcelain", "--untracked-files=no")
    return {
        "commit": commit.strip() if commit else None,
        "dirty": None if changes is None else bool(changes.strip()),
    }


def _version(package: str) -> str | None:
    try:
        return version(package)
    except PackageNotFoundError:
        return None


_CAPTURED: dict | None = None  # this command's, taken as it started (``capture``)


def capture(argv: list[str]) -> None:
    """Takes this command's provenance as it starts (``cli.main``): the code that runs is
    the code of that moment, whatever lands in the tree while it runs."""
    global _CAPTURED
    _CAPTURED = provenance(["pps-drake", *argv])


def provenance(argv: list[str] | None = None) -> dict:
    """The provenance record: ``commit``, ``dirty``, ``package``, ``drake``, ``python`` and
    ``command``. Without ``argv``, the command's own as ``capture`` took it at its start
    (where nothing captured it, as in a Python session: the state now, ``command`` None)."""
    from pps_drake import __version__

    if argv is None and _CAPTURED is not None:
        return dict(_CAPTURED)
    return {
        **code_state(),
        "package": __version__,
        "drake": _version("drake"),
        "python": sys.version.split()[0],
        "command": None if argv is None else list(argv),
    }
