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
OUTCOME_LABELS = {
    "grasp": "grasp",
    "palmar bump": "Palmar bump",
    "bump": "moved, no grasp",
    "miss": "missed",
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
    columns = min(len(by_method), 3)
    rows = -(-len(by_method) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(6 * columns, 4.8 * rows), squeeze=False)
    for ax in axes.flat[len(by_method) :]:
        ax.axis("off")
    for ax, (name, records) in zip(axes.flat, by_method.items(), strict=False):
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
                    label=f"{OUTCOME_LABELS[kind]} ({len(points)})",
                    edgecolors="k",
                    linewidths=0.3,
                )
        ax.set_title(name, fontsize=11)
        ax.axis("off")
        ax.legend(fontsize=8, loc="lower left")
    return _save(fig, path)


def cosine_title(pair: str) -> str:
    """``p-pf`` as cos(v_p, v_pf): the finger directions at n_p and n_f (v_p, v_f) and the
    moves between the hand centres and the target's (v_pf, v_pt, v_ft), grasp paper §V.B."""
    a, b = pair.split("-")
    return rf"$\cos(v_{{{a}}}, v_{{{b}}})$"


def cosines(records: list[dict], path: Path) -> Path:
    """§V.B: the pairwise cosine similarities of each trial's final edge, grasps against
    the rest (the pairs with v_ft are the paper's uninformative ones)."""
    fig, axes = plt.subplots(2, 5, figsize=(14, 5.5), sharex=True)
    for ax, pair in zip(axes.flat, COSINE_PAIRS, strict=True):
        for grasped in (False, True):
            values = [
                r["plan"]["cosines"][pair]
                for r in records
                if r.get("plan") and "cosines" in r["plan"] and r["truth"]["grasp"] == grasped
            ]
            values = [v for v in values if np.isfinite(v)]
            if values:
                style = (
                    {"color": "tab:green", "alpha": 0.8}
                    if grasped
                    else {"color": "0.35", "histtype": "step", "linewidth": 1.5}
                )
                ax.hist(
                    values,
                    bins=np.linspace(-1, 1, 21),
                    label=f"{'grasp' if grasped else 'no grasp'} ({len(values)})",
                    **style,
                )
        ax.set_title(cosine_title(pair), fontsize=10)
    for ax in axes[1]:
        ax.set_xlabel("cosine")
    for ax in axes[:, 0]:
        ax.set_ylabel("final edges")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(
        "pairwise cosines of the final edge (§V.B): v_p, v_f the fingers at n_p, n_f; "
        "v_pf, v_pt, v_ft the moves between the hand centres and the target's"
    )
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


def final_move_length(record: dict, q: np.ndarray) -> float | None:
    """The final move's length ‖q_f − q_p‖ (rad): n_p to eq. 4's q_final, else to n_f."""
    plan = record.get("plan")
    if not plan or plan.get("n_f") is None:
        return None
    end = plan.get("q_final")
    end = q[plan["n_f"]] if end is None else np.asarray(end)
    return float(np.linalg.norm(end - q[plan["path"][-1]]))


def landing_by_final_move(records: list[dict], q: np.ndarray, path: Path) -> Path:
    """For people: the experimenter's landing error (fingertips at the final configuration
    to the target's centre, 3D) against the final move's length, by method and outcome:
    eq. 4 refines where the move is short and the local model holds."""
    rows = [r for r in records if "landing_error_cm" in r["truth"]]
    methods = sorted({r["method"] for r in rows})
    fig, axes = plt.subplots(1, max(1, len(methods)), figsize=(4 * max(1, len(methods)), 3.5))
    for ax, method in zip(np.atleast_1d(axes), methods, strict=False):
        for name, colour in OUTCOME_COLOURS.items():
            mine = [r for r in rows if r["method"] == method and outcome(r["truth"]) == name]
            x = [final_move_length(r, q) for r in mine]
            y = [r["truth"]["landing_error_cm"] for r in mine]
            ax.scatter(x, y, s=14, color=colour, label=f"{OUTCOME_LABELS[name]} ({len(mine)})")
        ax.set(title=method, xlabel="final move (rad)", ylabel="landing error (cm)")
        ax.legend(fontsize=7)
    fig.suptitle("where the final move sends the hand (experimenter's kinematics)")
    return _save(fig, path)


DOWN_BINS = (-1.0, 0.2, 0.4, 0.6, 0.8, 1.0)  # cosine of the fingers with straight down


def grasps_by_approach(records: list[dict], path: Path) -> Path:
    """For people: the share of trials that grasped against the fingers' direction on
    arrival (ground truth: the cosine of the fingers with straight down, 1 pointing down),
    per method, the trials per bin written beside each point."""
    rows = [r for r in records if r["truth"].get("fingers_down") is not None]
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    centres = [(a + b) / 2 for a, b in zip(DOWN_BINS[:-1], DOWN_BINS[1:], strict=True)]
    for method in sorted({r["method"] for r in rows}):
        down = np.array([r["truth"]["fingers_down"] for r in rows if r["method"] == method])
        won = np.array([r["truth"]["grasp"] for r in rows if r["method"] == method], bool)
        tried, _ = np.histogram(down, DOWN_BINS)
        grasped, _ = np.histogram(down[won], DOWN_BINS)
        share = np.where(tried > 0, grasped / np.maximum(tried, 1), np.nan)
        (line,) = ax.plot(centres, share, "o-", label=method)
        for x, y, n in zip(centres, share, tried, strict=True):
            if n:
                ax.annotate(
                    str(n),
                    (x, y),
                    fontsize=6,
                    color=line.get_color(),
                    xytext=(3, 3),
                    textcoords="offset points",
                )
    ax.set(xlabel="fingers with straight down on arrival (cosine, truth)", ylabel="share grasped")
    ax.set_ylim(-0.03, 1.05)
    ax.legend(fontsize=7)
    ax.set_title("grasps by approach direction")
    return _save(fig, path)


def place_errors(records: list[dict], path: Path) -> Path:
    """Experiment 3 (ours): where each carried block came to rest against the mark's centre,
    seen from above (ground truth), by outcome, with the mark's disc and the place
    tolerance; beside it the errors' distribution."""
    carried = [r["truth"] for r in records if r["truth"].get("carried")]
    fig, (top, hist) = plt.subplots(1, 2, figsize=(9, 4))
    kinds = {
        "placed": ("tab:green", lambda t: t["place"]),
        "not upright or still moving": (
            "tab:orange",
            lambda t: not t["place"] and t["place_error_cm"] <= 3.0,
        ),
        "off the mark": ("tab:red", lambda t: not t["place"] and t["place_error_cm"] > 3.0),
    }
    for label, (colour, keep) in kinds.items():
        mine = [t for t in carried if keep(t)]
        dx = [100 * (t["pose_settled"][0] - t["mark_end"][0]) for t in mine]
        dy = [100 * (t["pose_settled"][1] - t["mark_end"][1]) for t in mine]
        top.scatter(dx, dy, s=16, color=colour, label=f"{label} ({len(mine)})")
    for radius, style in ((4.0, "-"), (3.0, "--")):
        top.add_patch(plt.Circle((0, 0), radius, fill=False, ls=style, color="tab:blue"))
    top.set(xlabel="x from the mark's centre (cm)", ylabel="y (cm)", aspect="equal")
    top.set_title("blocks at rest (the block's base; mark, 3 cm)", fontsize=9)
    top.legend(fontsize=7)
    errors = [t["place_error_cm"] for t in carried]
    hist.hist(errors, bins=np.arange(0, max([10.0, *errors]) + 1, 1.0), color="tab:gray")
    hist.axvline(3.0, ls="--", color="tab:blue")
    hist.set(xlabel="block's centre to the mark's, from above (cm)", ylabel="carries")
    fig.suptitle(f"Experiment 3 (ours): carry and place, {len(carried)} of {len(records)} carried")
    return _save(fig, path)
