"""The report of a ``pps-drake reproduce`` run: every experiment's numbers beside the
papers', pooled over the seeds with 95% Wilson intervals and per seed, the graphs, the
commands and their wall times, the machine, and how our method departs from the papers'.
Written as Markdown (``report.md``, figures linked) and HTML (``report.html``, figures
embedded, one file a browser opens)."""

from __future__ import annotations

import base64
import html
import json
import os
import platform
import sys
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path

from pps_drake.agent.methods import BY_NAME, GRASP_METHODS
from pps_drake.experiments.results import pool_results, wilson_interval, with_clusters
from pps_drake.graph.store import GraphFileError, graph_summary
from pps_drake.run_plan import FULL, LITERAL, OURS, exp6_graphs

PACKAGES = ("pps_drake", "drake", "numpy", "scipy", "networkx", "opencv-python-headless")

METRICS_6 = ("reach", "avoid", "both")
FIGURE_CAPTIONS = {
    "fig5_thresholds.png": "The change threshold a_c per camera between the unchanged and "
    "changed clusters of IOUs (reach paper Fig. 5)",
    "fig6_p_bump_given_b.png": "P(Bump | B) per feature set, after babbling (P0) and after "
    "learning to reach (P1) (reach paper Fig. 6)",
    "fig8_reach.png": "Full, partial and either reaches beside the paper's (reach paper Fig. 8)",
    "fig9_reach_avoid.png": "Reach, avoid and both beside the paper's (reach paper Fig. 9)",
    "fig_practice.png": "Reach practice with the Palmar reflex: reach, grasp and Palmar bump",
    "fig_practice_placements.png": "The practice's placements as the camera sees them, by outcome",
    "fig3_openness.png": "Source grasps repeated at each gripper opening (grasp paper Fig. 3)",
    "fig_wrist.png": "The wrist's practice: grasps by the opening's offset to the target's "
    "axis, and that offset against the true angle to the block's short side",
    "fig_wrist_placements.png": "The wrist practice's placements, by outcome",
    "fig4_methods.png": "Reach, grasp and Palmar bump by method, beside the paper's "
    "(grasp paper Fig. 4)",
    "fig5_placements.png": "The 40 placements as the camera sees them, by outcome, per method "
    "(grasp paper Fig. 5)",
    "fig_cosines.png": "The final edge's pairwise cosines (§V.B), grasps against the rest",
    "fig_landing.png": "Where the final move sends the fingertips: the landing error against "
    "the final move's length, by method and outcome",
    "fig_approach.png": "Grasps by approach direction: the share grasped against the fingers' "
    "cosine with straight down on arrival",
}
# Each experiment's folder name in a seed's folder, with its title.
EXPERIMENTS = {
    "reach": [
        ("exp2_babble", "Experiments 2-3: babbling, perceived Bumps (reach paper §III)"),
        ("exp4_reach", "Experiment 4: learning to reach (reach paper Fig. 7)"),
        ("exp5_reach_avoid_learning", "Experiment 5: reach and avoid in the Learning Graph"),
        ("exp6_reach_avoid_sampled", "Experiment 6: reach and avoid in our sampled graph"),
        (
            "exp6_reach_avoid_literal",
            "Experiment 6 in the paper's literal graph (uniform sampling, hull swept regions)",
        ),
    ],
    "grasp": [
        ("practice", "Reach practice with the Palmar reflex (grasp paper §IV, §VI.A)"),
        ("exp1", "Experiment 1: the open gripper (grasp paper Fig. 3)"),
        ("wrist", "The wrist's practice (ours, beyond the paper)"),
        ("exp2", "Experiment 2: choosing the final edge (grasp paper Figs. 4, 5)"),
    ],
}
PAPER_TITLES = {
    "reach": "Learning to reach (Juett & Kuipers, the reach paper)",
    "grasp": "Learning to grasp (Juett & Kuipers, the grasp paper)",
}

DEPARTURES = [
    "Drake's SceneGraphCollisionChecker replaces MoveIt in sampling the graphs; every edge's "
    "interpolation is collision-checked, and colliding edges are dropped.",
    "Our sampled reach graph keeps only configurations where some camera sees the gripper "
    "(hand-in-view sampling); the paper sampled uniformly. Experiment 6 runs in the paper's "
    "literal graph too (uniform, hull swept regions) where the run's scale has it.",
    "Swept regions are rendered exactly along each move (frames 0.1 rad apart) and carry when "
    "each pixel was covered (moments); the paper took the hull of the endpoints' masks.",
    "The synchronous features: a move meets an object in two cameras or more only if it "
    "covers the object in them at the same moment.",
    "Naive Bayes's planning model is tempered (a temperature fitted by cross-validation).",
    "The grasp graph is babbled around the Learning Graph's nine postures (the reach paper's "
    "experimenter-guided poses, solved here with the gripper pointing down 2 cm above the "
    "table), each joint moved by a normal step of 0.35 rad, where the depth camera sees the "
    "hand near the surface beneath it (natural-near-surface), and joins nodes closer than "
    "0.57 rad; the paper's graph came from the reach work's babbling. The grasp graph "
    "inherits the downward hand. Babbled over the whole joint box instead (hand-near-surface, "
    "the same 3000 nodes and radius, development seed 2), the graph falls into 1800 "
    "components (the largest 129 nodes, |N_J| 156) and its practice plans no grasp.",
    "Eq. 4 brings the fingers' ends (c + v of the segmented gripper, where the break beam "
    "crosses) onto the target's centre, with their local Jacobian; the paper moves the "
    "gripper segment's centre of mass, which drove our fingers into the table in all 40 "
    "trials at a development seed (and the fingertip halves' centre in all 120 at three).",
    "The grasp scenario's fingers press with the Baxter URDF's effort limit (a stiffer finger "
    "gain than the reach scenario's), so that a block between them does not slide out as the "
    "arm retreats.",
    "A perceived grasp needs the Palmar reflex holding (the gripper's state) as well as the "
    "object gone from its place and its colour touching the hand; a grasp by ground truth "
    "needs the hand to have retreated 2 cm or more with the object in it.",
    # Our grasp methods, beyond the paper's, each with its own line.
    *(m.departure for m in GRASP_METHODS if m.departure),
]


@dataclass
class Document:
    """Headings, paragraphs, tables and figures, written out as Markdown or HTML."""

    root: Path
    blocks: list[tuple] = field(default_factory=list)

    def heading(self, level: int, text: str) -> None:
        self.blocks.append(("h", level, text))

    def para(self, text: str) -> None:
        self.blocks.append(("p", text))

    def bullets(self, items: list[str]) -> None:
        self.blocks.append(("ul", items))

    def table(self, header: list[str], rows: list[list[str]]) -> None:
        self.blocks.append(("table", header, rows))

    def figure(self, path: Path, caption: str) -> None:
        self.blocks.append(("img", path, caption))

    def markdown(self) -> str:
        out = []
        for block in self.blocks:
            kind = block[0]
            if kind == "h":
                out.append("#" * block[1] + " " + block[2])
            elif kind == "p":
                out.append(block[1])
            elif kind == "ul":
                out.append("\n".join(f"- {item}" for item in block[1]))
            elif kind == "table":
                header, rows = block[1], block[2]
                lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
                lines += [
                    "| " + " | ".join(c.replace("|", "\\|") for c in row) + " |" for row in rows
                ]
                out.append("\n".join(lines))
            else:
                relative = os.path.relpath(block[1], self.root)
                out.append(f"![{block[2]}]({relative})")
        return "\n\n".join(out) + "\n"

    def html(self, title: str) -> str:
        out = [
            "<!DOCTYPE html>",
            f'<html><head><meta charset="utf-8"><title>{html.escape(title)}</title>',
            "<style>body{font-family:sans-serif;max-width:70em;margin:2em auto;padding:0 1em}"
            "table{border-collapse:collapse}td,th{border:1px solid #bbb;padding:2px 6px;"
            "text-align:left}img{max-width:100%}figcaption{font-style:italic}</style>",
            "</head><body>",
        ]
        for block in self.blocks:
            kind = block[0]
            if kind == "h":
                out.append(f"<h{block[1]}>{html.escape(block[2])}</h{block[1]}>")
            elif kind == "p":
                out.append(f"<p>{html.escape(block[1])}</p>")
            elif kind == "ul":
                items = "".join(f"<li>{html.escape(i)}</li>" for i in block[1])
                out.append(f"<ul>{items}</ul>")
            elif kind == "table":
                head = "".join(f"<th>{html.escape(h)}</th>" for h in block[1])
                body = "".join(
                    "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>"
                    for row in block[2]
                )
                out.append(f"<table><tr>{head}</tr>{body}</table>")
            else:
                data = base64.b64encode(Path(block[1]).read_bytes()).decode()
                out.append(
                    f'<figure><img alt="{html.escape(block[2])}" '
                    f'src="data:image/png;base64,{data}"><figcaption>'
                    f"{html.escape(block[2])}</figcaption></figure>"
                )
        out.append("</body></html>")
        return "\n".join(out) + "\n"


def _percent(rate: float | None) -> str:
    return "–" if rate is None else f"{100 * rate:.1f}%"


def _counted(entry: dict | None) -> str:
    if entry is None:
        return "–"
    text = f"{entry['count']}/{entry['n']} = {_percent(entry['rate'])}"
    interval = rate_interval(entry)
    if interval:
        low, high = interval
        text += f" [{100 * low:.0f}, {100 * high:.0f}]"
        if entry.get("ci95_cluster"):
            text += f" by {entry['cluster']}"
    return text


def rate_interval(entry: dict) -> list[float] | None:
    """The 95% interval a rate is judged by: Wilson's, or for trials in correlated clusters
    the wider of Wilson's and the cluster bootstrap's (the bootstrap alone has no width
    when every cluster shares one rate, every source grasping at 100 % open, say)."""
    wilson, cluster = entry.get("ci95"), entry.get("ci95_cluster")
    if wilson and cluster:
        return [min(wilson[0], cluster[0]), max(wilson[1], cluster[1])]
    return cluster or wilson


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


def metric_words(name: str) -> str:
    """A metric's name in words: ``cosine-jacobian.palmar_bump`` as "cosine-jacobian:
    Palmar bump", ``grasp@70`` as "grasp at 70 % open"."""
    words = {
        "palmar_bump": "Palmar bump",
        "struck_table": "struck the table",
        "grasp_first": "grasp on the first attempt",
    }
    method, _, key = name.rpartition(".")
    if method in BY_NAME and BY_NAME[method].retries and key == "grasp":  # beside grasp_first
        key = "grasp (within its attempts)"
    key = words.get(key, key.replace("_", " "))
    if "@" in key:
        what, _, opening = key.partition("@")
        key = f"{what} at {opening} % open"
    return f"{method}: {key}" if method else key


def verdict(ground_truth: dict | None, paper: float | None) -> tuple[str, str]:
    """A word for our rate against the paper's number, and why: "matches" when the paper's
    number lies within our 95% interval, "above" or "below" when the whole interval does;
    "not comparable" without a paper number or trials."""
    if paper is None:
        return "not comparable", "the paper gives no number"
    if not ground_truth or not ground_truth.get("n"):
        return "not comparable", "no trials"
    low, high = rate_interval(ground_truth) or (ground_truth["rate"],) * 2
    if low > paper:
        return "above", "our whole 95% interval lies above the paper's number"
    if high < paper:
        return "below", "our whole 95% interval lies below the paper's number"
    return "matches", "the paper's number lies within our 95% interval"


def fold_closed(metrics: dict) -> dict:
    """Fig. 3's closed gripper: every opening where the paper saw no grasp (``grasp@k`` with
    paper 0), as one row ``grasp@first-last``; the other metrics as they are."""
    closed = [k for k, m in metrics.items() if k.startswith("grasp@") and m["paper"] == 0.0]
    if len(closed) < 2:
        return dict(metrics)
    folded = {}
    for kind in ("ground_truth", "perceived"):
        if any(metrics[k].get(kind) is None for k in closed):
            folded[kind] = None
            continue
        count = sum(metrics[k][kind]["count"] for k in closed)
        n = sum(metrics[k][kind]["n"] for k in closed)
        rate = count / n if n else None
        folded[kind] = {"count": count, "n": n, "rate": rate, "ci95": wilson_interval(count, n)}
        parts = [metrics[k][kind].get("by_cluster") for k in closed]
        if all(parts) and len({len(p) for p in parts}) == 1:  # the same sources, in order
            per_source = zip(*parts, strict=True)
            by_cluster = [[sum(c) for c in zip(*rows, strict=True)] for rows in per_source]
            name = metrics[closed[0]][kind]["cluster"]
            folded[kind] = with_clusters(folded[kind], by_cluster, name)
    openings = [k.partition("@")[2] for k in closed]
    name = f"grasp@{openings[0]}-{openings[-1]}"
    rest = {k: m for k, m in metrics.items() if k not in closed}
    return {name: {"paper": 0.0, **folded}} | rest


PRACTICE_OPENING_KEY = "grasp@100"  # Experiment 1's row at the practice's own opening


def verdict_note(name: str, metrics: dict, runs: list[tuple[int, Path, dict]]) -> str:
    """What a verdict row's reader should know beside it: how many final-edge attempts a
    grasp method makes (its first attempt beside within them, for one that retries), how
    often it struck the table; the Naive Bayes beside always naming the majority class;
    Experiment 1's row at the practice's opening, which repeats the practice's perceived
    grasps."""
    notes = []
    method, _, key = name.rpartition(".")
    if method in BY_NAME and key == "grasp":
        first = (metrics.get(f"{method}.grasp_first") or {}).get("ground_truth")
        within = (metrics.get(name) or {}).get("ground_truth")
        if BY_NAME[method].retries and first and within:
            notes.append(
                f"first attempt {first['count']}/{first['n']}, within its "
                f"{BY_NAME[method].retries + 1} attempts {within['count']}/{within['n']}"
            )
        elif not BY_NAME[method].retries:
            notes.append("one final-edge attempt")
        struck = (metrics.get(f"{method}.struck_table") or {}).get("ground_truth")
        if struck:
            notes.append(f"struck the table in {struck['count']}/{struck['n']}")
    if name == "nb_accuracy":
        shares = [
            max(nb["positives"], nb["examples"] - nb["positives"]) / nb["examples"]
            for _, _, data in runs
            if (nb := data.get("naive_bayes") or {}).get("examples")
        ]
        if shares:
            notes.append(f"always naming the majority class: {_percent(sum(shares) / len(shares))}")
    repeats = [(data.get("measures") or {}).get("repeats_per_opening") for _, _, data in runs]
    if name == PRACTICE_OPENING_KEY and not all(repeats):
        notes.append(
            "repeats the practice's perceived grasps at their own placements and opening: "
            "perceived 100% by construction; ground truth counts how many of them were real"
        )
    elif name.startswith("grasp@") and repeats and all(repeats):
        notes.append(f"each source grasp re-placed {min(repeats)} times, a few mm off")
    return "; ".join(notes)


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
            rows.append([paper, title, metric_words(name), _percent(m["paper"]),
                         _counted(m["ground_truth"]), word,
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
        row = [metric_words(name), _percent(m["paper"]), _counted(m["ground_truth"])]
        row.append(_counted(m["perceived"]))
        row.append(_counted(m.get("agreement")))
        if len(seeds) > 1:
            per_run = m.get("runs", {})
            row += [_percent(per_run[k]["rate"]) if k in per_run else "" for k in names]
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
            [which, g.sampling, g.swept, sync] + [_counted(m[k]["ground_truth"]) for k in METRICS_6]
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
                f"{_percent(nb['cross_validated_accuracy'])} against {_percent(majority)} for "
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
