"""Figures of the grasp paper's experiments: Fig. 3 (openness), Fig. 4 (rates by method),
Fig. 5 (the placements as the camera sees them, by outcome) and §V.B's cosine
distributions for grasps and non-grasps."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pps_drake.experiments.figures import _save, plt

OUTCOME_COLOURS = {
    "grasp": "tab:green",
    "palmar bump": "tab:orange",
    "bump": "tab:blue",
    "miss": "tab:red",
}
COSINE_PAIRS = ("p-f", "p-pf", "p-pt", "f-pf", "f-pt", "pf-pt", "ft-p", "ft-f", "ft-pf", "ft-pt")


def outcome(truth: dict) -> str:
    if truth["grasp"]:
        return "grasp"
    if truth["palmar_bump"]:
        return "palmar bump"
    return "bump" if truth["reach"] else "miss"


def figure_3(metrics: dict, openings, path: Path) -> Path:
    """Fig. 3: share of the source grasps repeated at each opening."""
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for key, colour, label in (
        ("ground_truth", "tab:green", "ground truth"),
        ("perceived", "tab:blue", "perceived"),
    ):
        values = [(metrics[f"grasp@{o}"][key] or {}).get("rate") for o in openings]
        ax.plot(
            openings, [np.nan if v is None else v for v in values], "o-", color=colour, label=label
        )
    paper = [metrics[f"grasp@{o}"]["paper"] for o in openings]
    ax.plot(
        openings, [np.nan if v is None else v for v in paper], "s", color="tab:gray", label="paper"
    )
    ax.set_xlabel("gripper opening during the approach (%)")
    ax.set_ylabel("source grasps repeated")
    ax.set_ylim(-0.03, 1.05)
    ax.set_title("Experiment 1: the open gripper (Fig. 3)")
    ax.legend(fontsize=8)
    return _save(fig, path)


def rate_panel(rows: dict[str, dict], title: str, path: Path) -> Path:
    """Fig. 4: reach, grasp and Palmar bump rates per method, ours (ground truth, perceived)
    beside the paper's."""
    kinds = ("reach", "grasp", "palmar_bump")
    fig, axes = plt.subplots(1, len(kinds), figsize=(4 * len(kinds), 3.5), sharey=True)
    x = np.arange(len(rows))
    for ax, kind in zip(axes, kinds, strict=True):
        for n, (key, colour) in enumerate(
            (("perceived", "tab:blue"), ("ground_truth", "tab:green"), ("paper", "tab:gray"))
        ):
            values = []
            for m in rows:
                entry = rows[m][kind].get(key)
                value = entry if isinstance(entry, (int, float)) else (entry or {}).get("rate")
                values.append(np.nan if value is None else value)
            ax.bar(x + (n - 1) * 0.27, values, 0.27, color=colour, label=key.replace("_", " "))
        ax.set_xticks(x, list(rows), rotation=20, fontsize=8)
        ax.set_title(kind.replace("_", " "))
        ax.set_ylim(0, 1.05)
    axes[0].legend(fontsize=7)
    fig.suptitle(title)
    return _save(fig, path)


def placements(graph, setting, by_method: dict[str, list[dict]], path: Path) -> Path:
    """Fig. 5: where the target stood, as the agent's camera saw it (its centre c_t over the
    camera's image at the home node), coloured by outcome; one panel per method."""
    camera = sorted(graph.cameras)[0]
    image = graph.cameras[camera].rgb[setting.home]
    fig, axes = plt.subplots(1, len(by_method), figsize=(4.2 * len(by_method), 3.6), squeeze=False)
    for ax, (name, records) in zip(axes[0], by_method.items(), strict=True):
        ax.imshow(image)
        for kind, colour in OUTCOME_COLOURS.items():
            points = [
                r["target_centre"][:2]
                for r in records
                if outcome(r["truth"]) == kind and r.get("target_centre")
            ]
            points = [p for p in points if np.all(np.isfinite(p))]
            if points:
                u, v = np.array(points).T
                ax.scatter(
                    u,
                    v,
                    s=18,
                    c=colour,
                    label=f"{kind} ({len(points)})",
                    edgecolors="k",
                    linewidths=0.3,
                )
        ax.set_title(name, fontsize=9)
        ax.axis("off")
        ax.legend(fontsize=6, loc="lower left")
    return _save(fig, path)


def cosines(records: list[dict], path: Path) -> Path:
    """§V.B: the pairwise cosine similarities of each trial's final edge, grasps against
    the rest (the pairs with v_ft are the paper's uninformative ones)."""
    fig, axes = plt.subplots(2, 5, figsize=(14, 5), sharex=True)
    for ax, pair in zip(axes.flat, COSINE_PAIRS, strict=True):
        for grasped, colour in ((True, "tab:green"), (False, "tab:red")):
            values = [
                r["plan"]["cosines"][pair]
                for r in records
                if r.get("plan") and "cosines" in r["plan"] and r["truth"]["grasp"] == grasped
            ]
            values = [v for v in values if np.isfinite(v)]
            if values:
                ax.hist(
                    values,
                    bins=np.linspace(-1, 1, 21),
                    alpha=0.6,
                    color=colour,
                    label=f"{'grasp' if grasped else 'no grasp'} ({len(values)})",
                )
        ax.set_title(pair, fontsize=9)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("pairwise cosine similarities of the final edge (§V.B)")
    return _save(fig, path)


def wrist_offsets(records: list[dict], learned: float | None, path: Path) -> Path:
    """The wrist practice (ours): the share of grasps by the opening's perceived offset to
    the target's axis, and that offset against the ground truth's angle between the opening
    and the block's short side on arrival."""
    rows = [r for r in records if (r.get("wrist") or {}).get("offset") is not None]
    offsets = np.degrees([r["wrist"]["offset"] for r in rows])
    grasped = np.array([r["truth"]["grasp"] for r in rows], bool)
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4))
    bins = np.arange(-7.5, 180, 15)  # one per offset of the practice, centred on it
    tried, _ = np.histogram(np.mod(offsets + 7.5, 180) - 7.5, bins)
    won, _ = np.histogram(np.mod(offsets[grasped] + 7.5, 180) - 7.5, bins)
    share = np.where(tried > 0, won / np.maximum(tried, 1), np.nan)
    left.bar(bins[:-1] + 7.5, share, width=14, color="tab:green")
    for x, n in zip(bins[:-1] + 7.5, tried, strict=True):
        left.text(x, 0.02, str(n), ha="center", fontsize=7)
    if learned is not None:
        left.axvline(np.degrees(learned), color="k", ls="--", label="learned offset")
        left.legend(fontsize=8)
    left.set(xlabel="opening to target axis, as perceived (deg)", ylabel="share grasped")
    left.set_ylim(0, 1)
    truth = [r["truth"].get("opening_to_short_side_deg") for r in rows]
    truth = np.array([np.nan if t is None else t for t in truth])
    for mask, colour, label in ((grasped, "tab:green", "grasp"), (~grasped, "tab:red", "other")):
        right.scatter(offsets[mask], truth[mask], s=14, color=colour, label=label)
    right.set(
        xlabel="opening to target axis, as perceived (deg)",
        ylabel="opening to the block's short side, truth (deg)",
    )
    right.legend(fontsize=8)
    fig.suptitle("wrist practice: the third grasp condition (§V.A), ours")
    return _save(fig, path)
