"""The report of a ``pps-drake reproduce`` run: every experiment's numbers beside the
papers', pooled over the seeds with 95% Wilson intervals and per seed, the graphs, the
commands and their wall times, the machine, and how our method departs from the papers'.
Written as Markdown (``report.md``, figures linked) and HTML (``report.html``, figures
embedded, one file a browser opens)."""

from __future__ import annotations

import json
import os
import platform
import sys
from importlib import metadata
from pathlib import Path

from pps_drake.experiments.results import pool_results
from pps_drake.graph.store import GraphFileError, graph_summary
from pps_drake.report.captions import (
    DEPARTURES,
    EXPERIMENTS,
    FIGURE_CAPTIONS,
    METRICS_6,
    PAPER_TITLES,
)
from pps_drake.report.document import Document
from pps_drake.report.verdicts import (
    counted,
    fold_closed,
    metric_words,
    percent,
    verdict,
    verdict_note,
)
from pps_drake.run_plan import FULL, LITERAL, OURS, exp6_graphs

PACKAGES = ("pps_drake", "drake", "numpy", "scipy", "networkx", "opencv-python-headless")


def _seed_folders(root: Path, paper: str) -> list[tuple[int, Path]]:
    folders = []
    for path in sorted((root / paper).glob("seed*")):
        if path.name[4:].isdigit():
            folders.append((int(path.name[4:]), path))
    return sorted(folders)


def _results(folder: Path) -> dict | None:
    path = folder / "results.json"
    return json.loads(path.read_text()) if path.is_file() else None


def _pooled(runs: list[tuple[int, Path, dict]]) -> dict:
    """The metrics every run has (seeds whose agents learned different methods differ),
    pooled over the runs (``experiments.results.pool_results``)."""
    shared = set.intersection(*(set(data["metrics"]) for _, _, data in runs))
    same = [
        (str(folder), data | {"metrics": {k: v for k, v in data["metrics"].items() if k in shared}})
        for _, folder, data in runs
    ]
    return pool_results(same, mixed_graphs=True)


def _verdicts(doc: Document, sections: list[tuple[str, str, dict, list]]) -> None:
    """The verdict table: one row per number the papers give (``sections``: paper, the
    experiment's title, its pooled metrics, its runs), with a note where a row needs one."""
    rows = []
    for paper, title, pooled, runs in sections:
        metrics = fold_closed(pooled["metrics"])
        for name, m in metrics.items():
            if m.get("paper") is None:
                continue
            word, _ = verdict(m["ground_truth"], m["paper"])
            rows.append([paper, title, metric_words(name), percent(m["paper"]),
                         counted(m["ground_truth"]), word,
                         verdict_note(name, pooled["metrics"], runs)])  # fmt: skip
    if not rows:
        return
    doc.heading(2, "Verdict")
    doc.para(
        "Every number the papers report, beside ours by ground truth (pooled over the seeds, "
        "with its 95% Wilson interval; where trials come in correlated clusters, Experiment "
        "1's repeats of one source trajectory or the wrist practice's offsets at one "
        "placement, the wider of that and a bootstrap over whole clusters, named beside it). "
        "matches: the paper's number lies within our interval; above, below: our whole "
        "interval lies above or below it. The note says where a match is thinner than it "
        "looks."
    )
    doc.table(["paper", "experiment", "metric", "paper's", "ours [95%]", "verdict", "note"], rows)


def _experiment_section(
    doc: Document, runs: list[tuple[int, Path, dict]], title: str, pooled: dict
) -> None:
    doc.heading(3, title)
    seeds = [seed for seed, _, _ in runs]
    several = len(seeds) > 1
    header = ["metric", "paper"]
    header += ["ground truth, pooled [95%]", "as perceived, pooled"] if several else [
        "ground truth [95%]", "as perceived"]  # fmt: skip
    header += ["perceived = ground truth"]
    header += [f"seed {s}" for s in seeds] if len(seeds) > 1 else []
    metrics = fold_closed(pooled["metrics"])
    # Fig. 3's openings without a paper number are in its figure, not in the table.
    in_figure = [k for k, m in metrics.items() if k.startswith("grasp@") and m["paper"] is None]
    names = list(next(iter(pooled["metrics"].values()))["runs"]) if pooled["metrics"] else []
    rows = []
    for name, m in metrics.items():
        if name in in_figure:
            continue
        row = [metric_words(name), percent(m["paper"]), counted(m["ground_truth"])]
        row.append(counted(m["perceived"]))
        row.append(counted(m.get("agreement")))
        if len(seeds) > 1:
            per_run = m.get("runs", {})
            row += [percent(per_run[k]["rate"]) if k in per_run else "" for k in names]
        rows.append(row)
    doc.table(header, rows)
    if in_figure:
        doc.para("The openings the paper gives no number for are in the figure.")
    trials = ", ".join(f"seed {seed}: {data['trials']}" for seed, _, data in runs)
    doc.para(f"Trials: {trials}.")
    _notes(doc, runs)
    for seed, folder, data in runs:
        for name in data.get("figures", []):
            if (folder / name).is_file():
                words = FIGURE_CAPTIONS.get(name, name)
                doc.figure(folder / name, f"{words} (seed {seed})" if several else words)


def _ablation(doc: Document, folders: list[tuple[int, Path]]) -> None:
    """Experiment 6 in every sampled graph the run has (``reproduce.exp6_graphs``): what
    each of our departures from the paper's literal graph adds, pooled over the seeds."""
    rows = []
    for g in exp6_graphs(FULL):
        runs = [
            (str(folder / g.out), data)
            for _, folder in folders
            if (data := _results(folder / g.out)) is not None
        ]
        if not runs:
            continue
        m = pool_results(runs)["metrics"]
        sync = "yes" if g.synchronous and g.swept == "exact" else "no"
        which = {OURS.out: "ours", LITERAL.out: "the paper's literal graph"}.get(g.out, "")
        rows.append(
            [which, g.sampling, g.swept, sync] + [counted(m[k]["ground_truth"]) for k in METRICS_6]
        )
    if len(rows) < 2:
        return
    doc.heading(3, "Experiment 6 in each sampled graph: what each departure adds")
    header = ["graph", "sampling", "swept regions", "synchronous contact"]
    doc.table(header + [f"{k}, ground truth [95%]" for k in METRICS_6], rows)
    doc.para(
        "The same agent (as Experiment 4 left it) and the same environments in every graph; "
        "a graph without moments (hull swept regions) has no synchronous contact, and the "
        "agent reads P(Bump | B) there over the sets that differ only in it, summed."
    )


def _notes(doc: Document, runs: list[tuple[int, Path, dict]]) -> None:
    """What an experiment learned beside its rates: Naive Bayes's accuracy beside the share
    of the majority class, the adopted opening, the wrist's offset, the change thresholds."""
    notes = []
    for seed, _, data in runs:
        nb = data.get("naive_bayes")
        if nb and nb.get("examples"):
            n, positives = nb["examples"], nb["positives"]
            majority = max(positives, n - positives) / n
            notes.append(
                f"seed {seed}: Naive Bayes cross-validated accuracy "
                f"{percent(nb['cross_validated_accuracy'])} against {percent(majority)} for "
                f"always the majority class ({n} examples)"
            )
        if "adopted_opening" in data:
            notes.append(f"seed {seed}: adopted opening {data['adopted_opening']}%")
        if "source_grasps" in data:
            notes.append(f"seed {seed}: {data['source_grasps']} source grasps repeated")
        if data.get("experiment") == "grasp-reach":
            until = data.get("trials_until_six_grasps")
            notes.append(
                f"seed {seed}: six grasps after {until} trials"
                if until
                else f"seed {seed}: fewer than six grasps in {data['trials']} trials"
            )
        wrist = data.get("wrist")
        if isinstance(wrist, dict) and wrist.get("offset_deg") is not None:
            notes.append(
                f"seed {seed}: adopted wrist offset {wrist['offset_deg']:.0f}° from the "
                f"target's axis ({wrist.get('grasps')} grasps perceived in the practice)"
            )
        elif isinstance(wrist, dict):
            notes.append(f"seed {seed}: no wrist offset adopted ({wrist.get('why', '')})")
        error = (data.get("measures") or {}).get("place_error_cm")
        if data.get("experiment") == "grasp-place" and error and error.get("n"):
            q1, q3 = error["quartiles"]
            notes.append(
                f"seed {seed}: {error['n']} blocks carried and let go; the block's centre "
                f"{error['median']:.1f} cm from the mark's (median; quartiles {q1:.1f}-"
                f"{q3:.1f} cm), placed within {error['tolerance']:.0f} cm, upright and at rest"
            )
        bumps = (data.get("metrics", {}).get("bump") or {}).get("ground_truth")
        if data.get("experiment") == "babble" and bumps and bumps["count"] == 0:
            notes.append(
                f"seed {seed}: no move moved the object in {bumps['n']} babble moves (ground "
                "truth): the change thresholds split image noise, and what the agent learned "
                "after them is noise too; babble longer (the papers' scale, without "
                "--quick) or at another seed (--seeds), in another --out"
            )
        if data.get("experiment") == "babble" and isinstance(data.get("thresholds"), dict):
            notes.append(f"seed {seed}: change thresholds {_camera_thresholds(data)}")
        threshold = data.get("threshold")
        if isinstance(threshold, dict) and "a" in threshold:
            a = threshold["a"]
            value = f"{a:.2f}" if isinstance(a, int | float) else "not learned"
            notes.append(f"seed {seed}: change threshold a = {value} ({threshold['fit']})")
    if notes:
        doc.bullets(notes)


def _camera_thresholds(babble: dict) -> str:
    """A babble's a_c per camera, each marked where it came from all cameras pooled or
    was not learned (``learning.events.camera_thresholds``)."""
    pooled = babble.get("thresholds_pooled") or {}
    unlearned = babble.get("thresholds_not_learned") or {}
    parts = [
        f"{camera} {a:.2f}" + (" (all cameras pooled)" if camera in pooled else "")
        for camera, a in sorted(babble["thresholds"].items())
    ]
    parts += [f"{camera} not learned" for camera in sorted(unlearned)]
    return ", ".join(parts)


def _graphs(doc: Document, root: Path, log: dict) -> None:
    """Each graph's summary: as its build recorded it (the file may be gone), else read
    from a file in the run's folder."""
    summaries: dict[str, dict | GraphFileError] = {
        key: entry["graph"] for key, entry in log["steps"].items() if "graph" in entry
    }
    for path in root.glob("*/seed*/*.h5"):
        key = str(path.relative_to(root))
        if key not in summaries:
            try:
                summaries[key] = graph_summary(path)
            except GraphFileError as e:
                summaries[key] = e
    rows = []
    for key, g in sorted(summaries.items()):
        if isinstance(g, GraphFileError):
            rows.append([key, "unreadable", str(g), "", "", "", "", "", ""])
            continue
        settings = g["settings"]
        made = [settings.get("sampling") or "", f"swept {settings.get('swept', '')}"]
        made.append(f"radius {settings['radius']}" if settings.get("radius") else "")
        stats = g.get("statistics") or {}
        edge = stats.get("median_edge_rad")
        error = stats.get("jacobian_error_ratio")
        rows.append(
            [
                key,
                g["kind"],
                ", ".join(m for m in made if m),
                str(g["nodes"]),
                str(g["edges"]),
                "" if edge is None else f"{edge:.2f}",
                str(stats.get("n_j", "")),
                "" if error is None else f"{error:.2f}",
                g["digest"][:12] + "…",
            ]
        )
    if rows:
        doc.heading(2, "Graphs")
        doc.para(
            "For a grasp graph: the median edge in joint space, the nodes with a local "
            "Jacobian (N_J, grasp paper §V.C; the paper's 2720 of 3000) and Ĵ's error on a "
            "move it was not fitted on, as a share of the move (0: exact, 1: no better "
            "than predicting no motion)."
        )
        doc.table(
            [
                "file",
                "kind",
                "made by",
                "nodes",
                "directed edges",
                "median edge (rad)",
                "|N_J|",
                "Ĵ error",
                "digest",
            ],
            rows,
        )


def _machine() -> list[str]:
    memory = ""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                memory = f", {int(line.split()[1]) / 2**20:.0f} GiB"
    except OSError:
        pass
    versions = []
    for package in PACKAGES:
        try:
            versions.append(f"{package} {metadata.version(package)}")
        except metadata.PackageNotFoundError:
            versions.append(f"{package} (not installed)")
    return [
        f"machine: {platform.platform()}, {os.cpu_count()} cores{memory}",
        f"Python {sys.version.split()[0]}; " + ", ".join(versions),
    ]


def _code(provenance: dict | None) -> str:
    """The commit a step ran at, short, marked where the tree had uncommitted changes."""
    if not provenance:
        return "not recorded"
    commit = provenance.get("commit")
    if commit is None:  # an installed package, or a checkout git could not read
        return f"no commit (package {provenance.get('package')})"
    return commit[:10] + (" (uncommitted changes)" if provenance.get("dirty") else "")


def _minutes(seconds: float) -> str:
    return f"{seconds / 60:.1f} min"


def write_report(root: Path, steps: list, log: dict, scale) -> Path:
    """Writes ``report.md`` and ``report.html`` in ``root`` from its results; returns the
    Markdown file's path."""
    root = Path(root)
    doc = Document(root)
    doc.heading(1, "pps_drake: both papers reproduced")
    settings = log["settings"]
    done = [s for s in steps if log["steps"].get(s.key, {}).get("outcome") == "done"]
    total = sum(log["steps"].get(s.key, {}).get("seconds", 0.0) for s in steps)
    scale_text = (
        "the papers' scale"
        if scale.name == "full"
        else f"{scale.name} scale, smaller than the papers' ({json.dumps(scale.counts())})"
    )
    workcell = (
        f" Workcell: {settings['scenario']}, in place of the paper's built-in scenario."
        if settings.get("scenario")
        else ""
    )
    doc.para(
        f"Papers: {', '.join(settings['papers'])}; seeds {', '.join(map(str, settings['seeds']))}; "
        f"{scale_text}.{workcell} {len(done)} of {len(steps)} steps done; wall time "
        f"{_minutes(total)}. "
        "Ground truth comes from the simulated plant; as perceived is the agent's own "
        "account from its cameras and joints. Rates carry 95% Wilson intervals."
    )
    if scale.name != "full":
        doc.para(
            "What this scale's numbers mean: each rate rests on a few trials, so its 95% "
            "interval spans tens of points and holds almost any paper number; the reach "
            "chain learns its thresholds and P(Bump | B) from a few dozen babble moves, which "
            "may move the object rarely or never (the babbling notes say so), and what it "
            "learns after them is as thin. The run shows that every step works end to end; "
            "its rates and verdicts confirm or refute nothing. The papers' scale (no --quick) "
            "gives numbers that do."
        )
    doc.bullets(_machine())
    found = {}
    for paper in settings["papers"]:
        for name, _ in EXPERIMENTS[paper]:
            runs = [
                (seed, folder / name, data)
                for seed, folder in _seed_folders(root, paper)
                if (data := _results(folder / name)) is not None
            ]
            if runs:
                found[paper, name] = (runs, _pooled(runs))
    _verdicts(doc, [(p, t, found[p, n][1], found[p, n][0]) for p in settings["papers"]
                    for n, t in EXPERIMENTS[p] if (p, n) in found])  # fmt: skip
    for paper in settings["papers"]:
        doc.heading(2, PAPER_TITLES[paper])
        folders = _seed_folders(root, paper)
        shown = 0
        for name, title in EXPERIMENTS[paper]:
            if (paper, name) in found:
                _experiment_section(doc, *found[paper, name][:1], title, found[paper, name][1])
                shown += 1
        if not shown:
            doc.para("No experiment of this paper has finished yet (Steps, below).")
        if paper == "reach":
            _ablation(doc, folders)
    _graphs(doc, root, log)
    doc.heading(2, "How our method departs from the papers'")
    doc.bullets(DEPARTURES)
    doc.heading(2, "Steps")
    rows = []
    for step in steps:
        if step.command.startswith("cp "):  # an agent file copied for a later step
            continue
        entry = log["steps"].get(step.key, {})
        outcome = entry.get("outcome", "not run")
        if entry.get("note"):
            outcome += f": {entry['note']}"
        seconds = entry.get("seconds")
        rows.append([step.command, outcome, "" if seconds is None else _minutes(seconds),
                     _code(entry.get("provenance"))])  # fmt: skip
    doc.table(["command (in the run's folder)", "outcome", "wall time", "code"], rows)
    md = root / "report.md"
    md.write_text(doc.markdown())
    (root / "report.html").write_text(doc.html("pps_drake: both papers reproduced"))
    return md
