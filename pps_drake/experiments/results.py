"""Experiment results: ``DIR/results.json`` beside the paper's numbers, and the per-trial
log ``DIR/trials.jsonl`` that is both the record and the checkpoint of a batch."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from scipy.stats import binomtest


def metric(
    gt: int,
    n: int,
    perceived: int | None = None,
    perceived_n: int | None = None,
    paper: float | None = None,
) -> dict:
    """One metric as the schema has it: ground truth, as perceived (or null), the paper."""
    return {
        "ground_truth": _rate(gt, n),
        "perceived": _rate(perceived, n if perceived_n is None else perceived_n)
        if perceived is not None
        else None,
        "paper": paper,
    }


def _rate(count: int, total: int) -> dict:
    return {"count": int(count), "n": int(total), "rate": count / total if total else None}


def wilson_interval(count: int, n: int, confidence: float = 0.95) -> list[float] | None:
    """The Wilson score interval of the rate count / n; None without trials."""
    if n == 0:
        return None
    ci = binomtest(int(count), int(n)).proportion_ci(confidence, method="wilson")
    return [float(ci.low), float(ci.high)]


# What runs pooled together must share: the same experiment of the same paper, scenario.
POOL_KEYS = ("experiment", "paper_experiment", "scenario")


def pool_results(runs: Sequence[tuple[str, dict]]) -> dict:
    """Several runs of one experiment (one per seed, say) as one sample: per metric, the
    counts and trials summed, the pooled rate with its 95% Wilson interval, every run's
    rate, and the paper's number. ``runs`` are (name, results.json contents); a run that is
    not of the first one's experiment, or lacks one of its metrics, is refused by name."""
    if not runs:
        raise ValueError("no results to pool")
    first_name, first = runs[0]
    metrics: dict[str, dict] = {}
    for name, data in runs:
        if not isinstance(data, dict) or not isinstance(data.get("metrics"), dict):
            raise ValueError(f"{name}: no 'metrics' object; is it an experiment's results.json?")
        for key in POOL_KEYS:
            if data.get(key) != first.get(key):
                raise ValueError(
                    f"{name}: {key} {data.get(key)!r}, but {first_name} has {first.get(key)!r}"
                )
        for metric_name in first["metrics"]:
            if metric_name not in data["metrics"]:
                raise ValueError(f"{name}: no metric {metric_name!r} (it is in {first_name})")
    for metric_name, head in first["metrics"].items():
        entries = [data["metrics"][metric_name] for _, data in runs]
        pooled = {"paper": head["paper"], "runs": {}}
        for view in ("ground_truth", "perceived"):
            parts = [e[view] for e in entries]
            if any(p is None for p in parts):
                pooled[view] = None
                continue
            count, n = sum(p["count"] for p in parts), sum(p["n"] for p in parts)
            pooled[view] = _rate(count, n) | {"ci95": wilson_interval(count, n)}
        for (name, data), e in zip(runs, entries, strict=True):
            pooled["runs"][name] = {"seed": data.get("seed"), "rate": e["ground_truth"]["rate"]}
        metrics[metric_name] = pooled
    return {key: first.get(key) for key in POOL_KEYS} | {"runs": len(runs), "metrics": metrics}


def rate_per_minute(done: int, minutes: float) -> float | None:
    """Trials (or edges) per minute of a run; None when it ran none (a resumed batch that
    was already complete only recomputes its results)."""
    return done / minutes if done > 0 and minutes > 0 else None


def write_json(path: Path, data: dict) -> Path:
    """Writes JSON atomically (numpy values and sets made plain)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, default=_plain))
    os.replace(tmp, path)
    return path


def write_results(out: Path, **fields) -> Path:
    return write_json(out / "results.json", fields)


def _plain(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (set, frozenset)):
        return sorted(value)
    raise TypeError(f"cannot write {type(value).__name__} to JSON")


def read_trials(path: Path) -> list[dict]:
    """The finished trials of a log (without its header)."""
    lines = [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]
    return lines[1:]


class TrialLog:
    """Append-only JSON lines, one finished trial each; re-reading it resumes a batch."""

    def __init__(self, path: Path, header: dict):
        self.path = path
        self.records: list[dict] = []
        if path.exists():
            lines = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
            if lines and lines[0].get("header") != header:
                raise ValueError(
                    f"{path} belongs to a different run ({lines[0].get('header')}); "
                    "use another --out or delete it"
                )
            self.records = lines[1:]
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps({"header": header}, default=_plain) + "\n")

    def append(self, record: dict) -> None:
        with self.path.open("a") as f:
            f.write(json.dumps(record, default=_plain) + "\n")
            f.flush()
            os.fsync(f.fileno())
        self.records.append(json.loads(json.dumps(record, default=_plain)))


def pose_to_list(X: RigidTransform) -> list[float]:
    """[x, y, z, roll, pitch, yaw] (m, rad)."""
    return [*X.translation().tolist(), *RollPitchYaw(X.rotation()).vector().tolist()]


def pose_from_list(values) -> RigidTransform:
    return RigidTransform(RollPitchYaw(values[3:6]), values[:3])
