"""Experiment results: ``DIR/results.json`` beside the paper's numbers, and the per-trial
log ``DIR/trials.jsonl`` that is both the record and the checkpoint of a batch."""

from __future__ import annotations

import hashlib
import json
import logging
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pps_drake.files import write_atomically
from pps_drake.provenance import provenance

log = logging.getLogger(__name__)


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


def judged(truth: Sequence[bool], seen: Sequence[bool], paper: float | None = None) -> dict:
    """A metric judged trial by trial twice, by ground truth and as the agent perceived it:
    ``metric``'s entries and ``agreement``, the trials whose perceived outcome equals the
    ground truth."""
    if len(truth) != len(seen):
        raise ValueError(f"{len(truth)} ground-truth outcomes against {len(seen)} perceived")
    agree = sum(bool(t) == bool(s) for t, s in zip(truth, seen, strict=True))
    out = metric(sum(map(bool, truth)), len(truth), sum(map(bool, seen)), paper=paper)
    return out | {"agreement": _rate(agree, len(truth))}


def _rate(count: int, total: int) -> dict:
    return {"count": int(count), "n": int(total), "rate": count / total if total else None}


def wilson_interval(count: int, n: int, confidence: float = 0.95) -> list[float] | None:
    """The Wilson score interval of the rate count / n; None without trials."""
    if n == 0:
        return None
    from scipy.stats import binomtest  # here: scipy.stats takes a while to import

    ci = binomtest(int(count), int(n)).proportion_ci(confidence, method="wilson")
    return [float(ci.low), float(ci.high)]


CLUSTER_DRAWS = 4000  # bootstrap resamples of a cluster interval


def cluster_interval(
    by_cluster: Sequence[Sequence[int]], confidence: float = 0.95, draws: int = CLUSTER_DRAWS
) -> list[float] | None:
    """The interval of a rate whose trials come in correlated clusters (repeats of one
    source trajectory, the offsets tried at one placement): a percentile bootstrap that
    resamples whole clusters, ``by_cluster`` as (count, n) per cluster, the rate the sum of
    counts over the sum of trials. The Wilson interval of the pooled count treats every
    trial as independent and is too narrow when a cluster's trials share their fate.
    Seeded, so the same clusters give the same interval. None without trials."""
    parts = np.asarray(by_cluster, dtype=np.float64).reshape(-1, 2)
    if not len(parts) or parts[:, 1].sum() == 0:
        return None
    rng = np.random.default_rng(0)
    pick = rng.integers(0, len(parts), (draws, len(parts)))
    counts, ns = parts[pick, 0].sum(axis=1), parts[pick, 1].sum(axis=1)
    rates = np.divide(counts, ns, out=np.zeros_like(counts), where=ns > 0)
    tail = 100 * (1 - confidence) / 2
    return [float(np.percentile(rates, tail)), float(np.percentile(rates, 100 - tail))]


def clustered(entry: dict | None, outcomes: Sequence[bool], clusters: Sequence, name: str):
    """A metric's view (``_rate``'s dict) with its trials' clusters: ``by_cluster`` (count,
    n) per cluster in first-seen order, the cluster's ``name`` and ``ci95_cluster``
    (``cluster_interval``). ``outcomes`` and ``clusters`` run trial by trial."""
    if entry is None:
        return None
    order: dict = {}
    for outcome, cluster in zip(outcomes, clusters, strict=True):
        count, n = order.get(cluster, (0, 0))
        order[cluster] = (count + bool(outcome), n + 1)
    return with_clusters(entry, [list(v) for v in order.values()], name)


def with_clusters(entry: dict, by_cluster: list, name: str) -> dict:
    """``entry`` with its trials' clusters: (count, n) per cluster ``by_cluster``, the
    clusters' ``name`` and their interval ``ci95_cluster`` (``cluster_interval``)."""
    return entry | {
        "cluster": name,
        "by_cluster": by_cluster,
        "ci95_cluster": cluster_interval(by_cluster),
    }


def judged_by_cluster(
    truth: Sequence[bool],
    seen: Sequence[bool],
    clusters: Sequence,
    name: str,
    paper: float | None = None,
) -> dict:
    """``judged``, each view with its cluster interval (``clustered``)."""
    out = judged(truth, seen, paper)
    out["ground_truth"] = clustered(out["ground_truth"], truth, clusters, name)
    out["perceived"] = clustered(out["perceived"], seen, clusters, name)
    return out


# What runs pooled together must share: the same experiment of the same paper, scenario.
POOL_KEYS = ("experiment", "paper_experiment", "scenario")


def pool_results(runs: Sequence[tuple[str, dict]], mixed_graphs: bool = False) -> dict:
    """Several runs of one experiment (one per seed, say) as one sample: per metric, the
    counts and trials summed, the pooled rate with its 95% Wilson interval, every run's
    rate, and the paper's number. ``runs`` are (name, results.json contents); a run that is
    not of the first one's experiment, or lacks one of its metrics, is refused by name, and
    so is a run given twice or a second run of one seed (the same trials again, not a
    larger sample). Runs in graphs of different kinds (the Learning Graph and a sampled
    one) are refused unless ``mixed_graphs``; the result then names the kinds."""
    if not runs:
        raise ValueError("no results to pool")
    first_name, first = runs[0]
    metrics: dict[str, dict] = {}
    seeds: dict = {}
    kinds: dict[str, str] = {}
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
        seed = data.get("seed")
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise ValueError(
                f"{name}: key 'seed' = {json.dumps(seed)}: expected a whole number, 0 or more "
                "(the seed the run was made at)"
            )
        if seed in seeds:
            other = seeds[seed]
            if _same_file(name, other):
                raise ValueError(f"{name} is given twice; its trials count once")
            raise ValueError(
                f"{name} and {other} are both runs of seed {seed}, the same trials again; "
                "pool runs of different seeds"
            )
        seeds[seed] = name
        # Results written before graph_kind was recorded do not say.
        kinds[name] = data.get("graph_kind", "unrecorded")
    if len(set(kinds.values())) > 1 and not mixed_graphs:
        named = ", ".join(f"{name}: {kind}" for name, kind in kinds.items())
        raise ValueError(
            f"these runs are in graphs of different kinds ({named}); pool one kind, or pass "
            "--mixed-graphs to pool them anyway"
        )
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
            if all("by_cluster" in p for p in parts):  # clusters of different seeds differ
                by_cluster = [c for p in parts for c in p["by_cluster"]]
                pooled[view] = with_clusters(pooled[view], by_cluster, parts[0]["cluster"])
        # Runs written before agreement was recorded do not say.
        parts = [e.get("agreement") for e in entries]
        if all(p is not None for p in parts):
            count, n = sum(p["count"] for p in parts), sum(p["n"] for p in parts)
            pooled["agreement"] = _rate(count, n) | {"ci95": wilson_interval(count, n)}
        for (name, data), e in zip(runs, entries, strict=True):
            pooled["runs"][name] = {"seed": data.get("seed"), "rate": e["ground_truth"]["rate"]}
        metrics[metric_name] = pooled
    return {key: first.get(key) for key in POOL_KEYS} | {
        "graph_kinds": sorted(set(kinds.values())),
        "runs": len(runs),
        "metrics": metrics,
    }


def _same_file(a: str, b: str) -> bool:
    try:
        return Path(a).resolve() == Path(b).resolve()
    except OSError:
        return a == b


def rate_per_minute(done: int, minutes: float) -> float | None:
    """Trials (or edges) per minute of a run; None when it ran none (a resumed batch that
    was already complete only recomputes its results)."""
    return done / minutes if done > 0 and minutes > 0 else None


def write_json(path: Path, data: dict) -> Path:
    """Writes JSON atomically (numpy values and sets made plain)."""
    return write_atomically(path, json.dumps(data, indent=2, default=_plain))


def write_results(out: Path, **fields) -> Path:
    """``out/results.json``: ``fields`` and the ``provenance`` of the code that made them."""
    return write_json(out / "results.json", {**fields, "provenance": provenance()})


def _plain(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (set, frozenset)):
        return sorted(value)
    raise TypeError(f"cannot write {type(value).__name__} to JSON")


class ExperimentError(ValueError):
    """An experiment that cannot start or resume as asked; the message says what to do."""


def _read_lines(path: Path) -> tuple[list[dict], int]:
    """The whole lines of a log, and the length in bytes they take. A last line cut short
    (the process killed while writing it) is left out; a damaged line before it is an
    error naming it."""
    data = Path(path).read_bytes()
    lines, end = [], 0
    for number, raw in enumerate(data.splitlines(keepends=True), start=1):
        whole = raw.endswith(b"\n")
        try:
            value = json.loads(raw) if raw.strip() else None
        except (json.JSONDecodeError, UnicodeDecodeError):
            value = ...
        if value is ... or (not whole and value is not None):
            if end + len(raw) == len(data):  # the last line: torn
                break
            raise ExperimentError(f"{path}: line {number} is not a JSON record; the log is damaged")
        if isinstance(value, dict):
            lines.append(value)
        elif value is not None:
            raise ExperimentError(f"{path}: line {number} is not a JSON object; the log is damaged")
        end += len(raw)
    return lines, end


def read_log(path: Path) -> list[dict]:
    """The whole lines of a log: its header, then its finished trials."""
    return _read_lines(path)[0]


def read_trials(path: Path) -> list[dict]:
    """The finished trials of a log (without its header)."""
    return read_log(path)[1:]


# What made a run folder besides its experiment's own settings, in its log's header: the
# workcell (``scenario``, a digest of its content) and the agent it began with (``agent``,
# ``agent_digest``), each checked on resume as the header's other keys are; the option
# that sets each, named when they differ. A log written before a key was recorded does not
# say, and is not checked on it.
IDENTITY = {"scenario": "--scenario", "agent": "--agent"}
# The options that set a header's keys, named in a refusal in this order.
OPTIONS = {
    "graph": "--graph",
    "seed": "--seed",
    "trials": "--trials",
    "limit": "--trials",
    "environments": "--trials",
    "placements": "--trials",
    "methods": "--method",
    "synchronous": "--without-synchronous",
    **IDENTITY,
}


@dataclass(frozen=True)
class Identity:
    """What made a run folder (``values``: keys of IDENTITY), for its log's header; ``also``:
    per key, further values that match the one recorded (the agent the run itself left
    behind, given again to finish or extend its results)."""

    values: dict
    also: dict = field(default_factory=dict)


def agent_digest(agent: dict) -> str:
    """A digest of what an agent has learned (``Knowledge.to_dict()``, or an agent file's
    JSON), without its history: agents that learned the same have one digest, whatever
    their history, and a run that only adds to the history leaves it as it was. Where its
    grasp practices were logged (their ``out`` folders) is not something learned either:
    the same practice run in another folder gives the same digest."""
    learned = dict(json.loads(json.dumps(agent, default=_plain)))
    learned.pop("history", None)
    if isinstance(learned.get("grasp"), dict):
        learned["grasp"] = {
            k: {kk: vv for kk, vv in v.items() if kk != "out"} if isinstance(v, dict) else v
            for k, v in learned["grasp"].items()
        }
    text = json.dumps(learned, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def check_agent_before(path: Path, identity: Identity | None) -> None:
    """Raises ExperimentError when ``path`` (a folder's ``agent_before.json``, the agent its
    run began with) holds another agent than the one given (``identity``), before the run
    reads it or writes over the given one: the run's own agent, finished, matches too."""
    if identity is None or "agent" not in identity.values or not path.exists():
        return
    try:
        began = agent_digest(json.loads(path.read_text()))
    except (OSError, ValueError, TypeError, AttributeError) as e:
        raise ExperimentError(
            f"{path}: cannot be read as an agent file ({e}); the folder is damaged: use "
            "another --out"
        ) from None
    given = identity.values["agent"]
    if began != given and given not in identity.also.get("agent", ()):
        raise ExperimentError(
            f"{path} holds the agent this folder's run began with: agent {began!r}, not "
            f"{given!r} (this --agent's); to resume it, give --agent the agent it began with "
            f"(a copy of {path.name} there is that agent), or use another --out"
        )


def _differences(stored: dict, header: dict, keys: list[str]) -> str:
    def one(k: str) -> str:
        text = f"{k} {_short(stored.get(k))}, not {_short(header.get(k))}"
        if k in IDENTITY:  # digests: say what they are of
            option = IDENTITY[k]
            text += f" (the {option} it began with, not this {option}'s)"
        return text

    return "; ".join(one(k) for k in keys)


def _short(value) -> str:
    return repr(value[:12] + "...") if isinstance(value, str) and len(value) > 16 else repr(value)


class TrialLog:
    """Append-only JSON lines, one finished trial each; re-reading it resumes a batch. A
    torn last line (the process killed while writing it) is dropped, with a word on stderr,
    and its trial runs again."""

    def __init__(self, path: Path, header: dict, identity: Identity | None = None):
        """``header``: the experiment's own settings; ``identity``: what made the folder,
        written with them in a new log and checked in an old one where it was recorded."""
        self.path = path
        self.records: list[dict] = []
        if path.is_dir():
            raise ExperimentError(f"{path}: is a directory, not a trial log")
        identity, also = (identity.values, identity.also) if identity else ({}, {})
        header = {**header, **identity}
        lines: list[dict] = []
        if path.exists():
            lines, end = _read_lines(path)
            stored = lines[0].get("header") if lines else None
            if lines and not isinstance(stored, dict):
                raise ExperimentError(f"{path}: line 1 is not a trial log's header")
            if lines:  # checked before the torn line is dropped: a refusal changes nothing
                self._check(stored, header, identity, also)
            size = path.stat().st_size
            if end < size:
                with path.open("r+b") as f:
                    f.truncate(end)
                kept = max(len(lines) - 1, 0)
                log.warning(
                    "pps-drake: %s: dropped its torn last line (%d bytes of an interrupted "
                    "write); %d whole trials kept",
                    path,
                    size - end,
                    kept,
                )
        if lines:
            self.records = lines[1:]
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps({"header": header}, default=_plain) + "\n")

    def _check(self, stored: dict, header: dict, identity: dict, also: dict) -> None:
        def differs(k: str) -> bool:
            if k in IDENTITY:
                if k not in stored or k not in identity:  # a log older than the key, or
                    return False  # a caller that does not say
                return stored[k] != header[k] and header[k] not in also.get(k, ())
            return stored.get(k) != header.get(k)

        keys = [k for k in {**stored, **header} if differs(k)]
        if keys:
            given = {**stored, **header}
            options = list(dict.fromkeys(o for k, o in OPTIONS.items() if k in given))
            raise ExperimentError(
                f"{self.path} holds another run of {stored.get('experiment')}: "
                f"{_differences(stored, header, keys)}; rerun it with the same arguments "
                f"({', '.join(options)}) to resume it, or use another --out"
            )

    def append(self, record: dict) -> None:
        with self.path.open("a") as f:
            f.write(json.dumps(record, default=_plain) + "\n")
            f.flush()
            os.fsync(f.fileno())
        self.records.append(json.loads(json.dumps(record, default=_plain)))


def pose_to_list(X) -> list[float]:
    """[x, y, z, roll, pitch, yaw] (m, rad) of a RigidTransform."""
    from pydrake.math import RollPitchYaw

    return [*X.translation().tolist(), *RollPitchYaw(X.rotation()).vector().tolist()]


def pose_from_list(values):
    from pydrake.math import RigidTransform, RollPitchYaw

    return RigidTransform(RollPitchYaw(values[3:6]), values[:3])
