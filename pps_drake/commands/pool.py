"""``pps-drake pool``: several runs of one experiment (one per seed, say) as one sample,
with 95% Wilson intervals beside the paper's numbers."""

from __future__ import annotations

import json
import logging
from pathlib import Path

from pps_drake.agent.agent_file import MAX_COUNT
from pps_drake.commands.args import UsageError, add_command

log = logging.getLogger(__name__)


def add(commands) -> None:
    pool = add_command(
        commands,
        "pool",
        help="pool several runs of one experiment (e.g. one per seed) into one sample",
    )
    pool.add_argument("results", nargs="+", help="results.json files of one experiment")
    pool.add_argument("--json", action="store_true", help="one JSON object")
    pool.add_argument(
        "--mixed-graphs",
        action="store_true",
        help="pool runs in graphs of different kinds (the Learning Graph and sampled ones) or "
        "settings (hull or exact swept regions, sampling, nodes), which are otherwise refused",
    )
    pool.set_defaults(run=run)


def run(args) -> int:
    from pps_drake.experiments.results import pool_results

    runs = []
    for path in args.results:
        if Path(path).is_dir():
            inside = Path(path) / "results.json"
            raise UsageError(f"{path}: is a folder; pool reads results.json files ({inside})")
        try:
            runs.append((path, json.loads(Path(path).read_text())))
        except (OSError, ValueError) as e:  # unreadable, not UTF-8, not JSON, vast numbers
            raise UsageError(f"{path}: {e}") from None
    same_workcell = check_same_settings(runs, mixed_graphs=args.mixed_graphs)
    # A workcell its logs show to be the first run's is named as the first run names it.
    named = runs[0][1].get("scenario") if isinstance(runs[0][1], dict) else None
    runs = [(p, d | {"scenario": named} if p in same_workcell else d) for p, d in runs]
    try:
        pooled = pool_results(runs, mixed_graphs=args.mixed_graphs)
    except ValueError as e:
        raise UsageError(str(e)) from None
    except (KeyError, TypeError) as e:
        raise UsageError(f"a metric of these results lacks the key {e}") from None
    if args.json:
        print(json.dumps(pooled, indent=2))
        return 0

    def percent(rate):
        return "–" if rate is None else f"{100 * rate:.0f}%"

    number = pooled["paper_experiment"]
    title = pooled["experiment"] + (f" (paper's Experiment {number})" if number else "")
    print(f"{title}, {pooled['runs']} runs; ground truth pooled [95% Wilson interval] (perceived)")
    if len(pooled["graph_kinds"]) > 1:
        print(f"  pooled over graphs of kinds {', '.join(pooled['graph_kinds'])} (--mixed-graphs)")
    for name, m in pooled["metrics"].items():
        gt, seen = m["ground_truth"], m["perceived"]
        low, high = gt["ci95"] or (None, None)
        line = f"  {name:<12} paper {percent(m['paper']):>4}  {gt['count']}/{gt['n']} "
        line += f"{percent(gt['rate'])} [{percent(low)}, {percent(high)}]"
        line += f" ({percent(seen['rate'])})" if seen else ""
        runs_text = ", ".join(f"{r['seed']}: {percent(r['rate'])}" for r in m["runs"].values())
        print(f"{line}  by seed {runs_text}")
    return 0


# ----------------------------------------------------------------- what runs must share
# Results keys that make a run a variant of its experiment: runs pooled must agree on each
# (a reach-avoid run --without-synchronous is an ablation, not more trials of the same).
SAME = ("experiment", "paper_experiment", "scenario", "synchronous")
# Keys of a trial log's header that say how each trial is made (Experiment 1's repeats of
# each source grasp and their re-placement, the wrist practice's offsets), not how many.
TRIAL_DESIGN = ("repeats", "replace", "offsets")
VIEWS = ("ground_truth", "perceived", "agreement")


def check_same_settings(runs: list[tuple[str, dict]], mixed_graphs: bool = False) -> set[str]:
    """Raises UsageError naming two of ``runs`` (results.json path, contents) and the key
    in which their settings differ, or a run whose counts cannot be (more of a metric's
    trials counted than it had): the experiment and its variant (``SAME``), the settings of
    their graphs (but their seeds; unless ``mixed_graphs``), the metrics they hold and
    which of them were also judged as perceived, and what their logs record of the trial
    design (``TRIAL_DESIGN``) and of the workcell (its digest: one --scenario file name can
    hold two). The graph's settings are its file's, found by the digest the results
    record (the --graph file of the command that wrote them, or the summary a
    ``reproduce`` run's steps.json keeps); a run whose graph is in neither is pooled with
    a warning that its settings were not compared. ``pool_results`` then checks the rest
    (graph kinds, a run given twice or a seed twice). Returns the runs whose workcell their
    logs show to be the first run's, whatever --scenario called it."""
    same_workcell: set[str] = set()
    for name, data in runs:
        if isinstance(data, dict) and isinstance(data.get("metrics"), dict):
            _check_counts(name, data)
            logged = (_trial_design(name) or {}).get("seed")
            if logged is not None and logged != data.get("seed"):
                raise UsageError(
                    f"{name}: key 'seed' = {json.dumps(data.get('seed'))}, but its trial log "
                    f"{Path(name).parent / 'trials.jsonl'} was run at seed {logged}: the "
                    "results were edited, or belong to another log; pool results as their "
                    "runs wrote them"
                )
    if len(runs) < 2:
        return same_workcell
    first_name, first = runs[0]
    if not isinstance(first, dict):
        return same_workcell  # pool_results names it
    first_metrics = first.get("metrics") if isinstance(first.get("metrics"), dict) else {}
    first_design = _trial_design(first_name)
    settings = {first_name: _graph_settings(first_name, first)}
    for name, data in runs[1:]:
        if not isinstance(data, dict) or not isinstance(data.get("metrics"), dict):
            continue  # pool_results names it
        design = _trial_design(name)
        digests = first_design is not None and design is not None
        digests = digests and None not in (design.get("scenario"), first_design.get("scenario"))
        for key in SAME:
            # One workcell named two ways ("grasp", a path to its YAML) is one: where both
            # logs record its digest, that is compared below instead of the name.
            if key == "scenario" and digests:
                same_workcell.add(name)
                continue
            if data.get(key) != first.get(key):
                _differ(name, first_name, key, data.get(key), first.get(key))
        for metric in data["metrics"]:
            if metric not in first_metrics:
                raise UsageError(
                    f"{name}: metric {metric!r} is not in {first_name}: runs of different "
                    "trial schemas (other code, or another --method); pool runs of one"
                )
        for metric in first_metrics:
            if metric not in data["metrics"]:
                raise UsageError(f"{name}: no metric {metric!r} (it is in {first_name})")
            ours, theirs = data["metrics"][metric], first_metrics[metric]
            if isinstance(theirs, dict) and _seen(ours) != _seen(theirs):
                judged, other = (name, first_name) if _seen(ours) else (first_name, name)
                raise UsageError(
                    f"{judged}: metric {metric!r} is judged as perceived too, but not in "
                    f"{other}: runs of different trial schemas; pool runs of one"
                )
        if first_design is not None and design is not None:
            for key in TRIAL_DESIGN:
                if design.get(key) != first_design.get(key):
                    _differ(
                        Path(name).parent / "trials.jsonl",
                        Path(first_name).parent / "trials.jsonl",
                        f"trial design {key}",
                        design.get(key),
                        first_design.get(key),
                    )
            # The workcell itself (a digest of its content): results name it as --scenario
            # was given, and one file name can hold two workcells. Logs older than it do not
            # say.
            ours, theirs = design.get("scenario"), first_design.get("scenario")
            if ours is not None and theirs is not None and ours != theirs:
                _differ(
                    Path(name).parent / "trials.jsonl",
                    Path(first_name).parent / "trials.jsonl",
                    f"workcell (scenario {data.get('scenario')!r} as it was then)",
                    ours,
                    theirs,
                )
        if mixed_graphs or data.get("graph_kind") != first.get("graph_kind"):
            continue  # kinds that differ: pool_results says so, and what to pass
        settings[name] = _graph_settings(name, data)
        ours, theirs = settings[name], settings[first_name]
        if ours is not None and theirs is not None:
            for key in sorted(set(ours) | set(theirs)):
                if key != "seed" and ours.get(key) != theirs.get(key):
                    raise UsageError(
                        f"{name}: its graph's setting {key} is {ours.get(key)!r}, but "
                        f"{first_name}'s is {theirs.get(key)!r}: runs in graphs of different "
                        "settings; pool runs in graphs of one, or pass --mixed-graphs to pool "
                        "them anyway"
                    )
    unknown = [name for name, found in settings.items() if found is None]
    if unknown and len(unknown) < len(settings):
        log.warning(
            "pps-drake: pool: the graph settings of %s are not found (neither the graph file "
            "its results name nor a reproduce run's steps.json beside it); pooled without "
            "comparing them",
            ", ".join(unknown),
        )
    return same_workcell


def _seen(metric: dict) -> bool:
    """Whether a metric was judged as perceived too (``results.metric``)."""
    return metric.get("perceived") is not None


def _differ(name, other, key: str, value, theirs) -> None:
    raise UsageError(
        f"{name}: {key} {value!r}, but {other} has {theirs!r}: runs of different settings; "
        "pool runs of one experiment and setting"
    )


def _check_counts(name: str, data: dict) -> None:
    """Each metric's counts: whole numbers, at most its trials (13 of 8 is no rate)."""
    for metric, entry in data["metrics"].items():
        if not isinstance(entry, dict):
            raise UsageError(f"{name}: metrics.{metric} is not an object; the file is damaged")
        for view in VIEWS:
            part = entry.get(view)
            if part is None:
                continue
            count = part.get("count") if isinstance(part, dict) else None
            n = part.get("n") if isinstance(part, dict) else None
            whole = all(isinstance(v, int) and not isinstance(v, bool) for v in (count, n))
            if not whole or not 0 <= count <= n <= MAX_COUNT:
                raise UsageError(
                    f"{name}: metrics.{metric}.{view} counts {count!r} of {n!r}: expected a "
                    "whole count from 0 to its trials; the file is damaged"
                )
            rate, expected = part.get("rate"), count / n if n else None
            if rate != expected and not (
                isinstance(rate, float) and expected is not None and abs(rate - expected) < 1e-9
            ):  # an edited rate of 7 would pool as 700 %
                raise UsageError(
                    f"{name}: metrics.{metric}.{view}.rate = {rate!r}, not count / n = "
                    f"{expected!r}; the file is damaged"
                )


def _trial_design(results: str) -> dict | None:
    """The header of the trial log beside ``results`` (its first line), if there is one."""
    try:
        with open(Path(results).parent / "trials.jsonl", encoding="utf-8") as f:
            header = json.loads(f.readline()).get("header")
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, AttributeError):
        return None
    return header if isinstance(header, dict) else None


def _graph_settings(results: str, data: dict) -> dict | None:
    """The settings of the graph the run's results name by digest: the --graph file of the
    command that wrote them (as given, or from a folder above the results), else the graph
    summary of a reproduce run's steps.json in a folder above; None where neither is."""
    digest = data.get("graph")
    if not isinstance(digest, str):
        return None
    above = list(Path(results).resolve().parents)
    command = (data.get("provenance") or {}).get("command") or []
    graph = None
    for i, word in enumerate(command):
        if word == "--graph" and i + 1 < len(command):
            graph = command[i + 1]
        elif isinstance(word, str) and word.startswith("--graph="):
            graph = word.split("=", 1)[1]
    if isinstance(graph, str):
        graph = Path(graph)
        places = (
            [graph] if graph.is_absolute() else [Path.cwd() / graph] + [d / graph for d in above]
        )
        for place in places:
            settings = _settings_in_file(place, digest)
            if settings is not None:
                return settings
    for folder in above:
        try:
            steps = json.loads((folder / "steps.json").read_text())["steps"]
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError):
            continue
        for entry in steps.values() if isinstance(steps, dict) else ():
            summary = entry.get("graph") if isinstance(entry, dict) else None
            if isinstance(summary, dict) and summary.get("digest") == digest:
                if isinstance(summary.get("settings"), dict):
                    return summary["settings"]
    return None


def _settings_in_file(path: Path, digest: str) -> dict | None:
    """A finished graph file's settings, if it is the graph of ``digest``."""
    if not path.is_file():
        return None
    try:
        import h5py

        from pps_drake.graph.store import FORMAT

        with h5py.File(path, "r") as f:
            if f.attrs.get("format") != FORMAT or not f.attrs.get("complete", False):
                return None
            if str(f.attrs.get("digest")) != digest:
                return None
            settings = json.loads(f.attrs["settings"])
    except (OSError, KeyError, ValueError, TypeError):
        return None
    return settings if isinstance(settings, dict) else None
