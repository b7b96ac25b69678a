"""results/evaluations.json, the ledger of every evaluation run: its shape, and that the one run
it calls reported is the run in results/ (steps.json's seeds)."""

import datetime
import json
import re
from pathlib import Path

RESULTS = Path(__file__).resolve().parent.parent / "results"
KEYS = {"seed", "papers", "code_commit", "date", "files", "reported", "summary", "source"}
HEX40 = re.compile(r"[0-9a-f]{40}")


def _ledger() -> dict:
    return json.loads((RESULTS / "evaluations.json").read_text())


def test_every_run_carries_the_ledger_fields():
    ledger = _ledger()
    assert isinstance(ledger["about"], str) and ledger["about"]
    runs = ledger["runs"]
    assert runs
    for run in runs:
        assert KEYS <= run.keys(), (run.get("seed"), KEYS - run.keys())
        assert type(run["seed"]) is int
        assert run["papers"] and set(run["papers"]) <= {"reach", "grasp"}
        assert run["code_commit"] is None or HEX40.fullmatch(run["code_commit"])
        datetime.date.fromisoformat(run["date"])
        files = run["files"]
        assert files is None or files == "results/" or HEX40.fullmatch(files["commit"])
        assert type(run["reported"]) is bool
        assert run["summary"] and run["source"]
    dates = [run["date"] for run in runs]
    assert dates == sorted(dates)


def test_the_one_reported_run_is_the_run_in_results():
    reported = [run for run in _ledger()["runs"] if run["reported"]]
    assert len(reported) == 1
    steps = json.loads((RESULTS / "steps.json").read_text())
    assert steps["settings"]["seeds"] == [reported[0]["seed"]]
    assert reported[0]["files"] == "results/"
    assert sorted(reported[0]["papers"]) == sorted(steps["settings"]["papers"])
