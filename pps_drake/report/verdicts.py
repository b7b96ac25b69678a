"""A number of ours beside the paper's: its count and 95% interval as the report writes it
(Wilson's, or for correlated trials the wider of that and the cluster bootstrap's), the
verdict (matches, above, below) and the note that says where a match is hollow."""

from __future__ import annotations

from pathlib import Path

from pps_drake.agent.methods import BY_NAME
from pps_drake.experiments.results import wilson_interval, with_clusters


def percent(rate: float | None) -> str:
    return "–" if rate is None else f"{100 * rate:.1f}%"


def counted(entry: dict | None) -> str:
    if entry is None:
        return "–"
    text = f"{entry['count']}/{entry['n']} = {percent(entry['rate'])}"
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
            notes.append(f"always naming the majority class: {percent(sum(shares) / len(shares))}")
    repeats = [(data.get("measures") or {}).get("repeats_per_opening") for _, _, data in runs]
    if name == PRACTICE_OPENING_KEY and not all(repeats):
        notes.append(
            "repeats the practice's perceived grasps at their own placements and opening: "
            "perceived 100% by construction; ground truth counts how many of them were real"
        )
    elif name.startswith("grasp@") and repeats and all(repeats):
        notes.append(f"each source grasp re-placed {min(repeats)} times, a few mm off")
    return "; ".join(notes)
