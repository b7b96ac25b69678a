"""The reach paper's figures from experiment records: Figs. 5, 6, 8 and 9."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from pps_drake.learning.bump_table import BumpTable, features_of  # noqa: E402
from pps_drake.learning.features import (  # noqa: E402
    ARM_CONTACT,
    COVER,
    SYNCHRONOUS,
    SYNCHRONOUS_COVER,
)


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figure_5(values: dict[str, np.ndarray], fits: dict[str, dict], path: Path) -> Path:
    """Fig. 5: per camera, the histogram of IOU(O_k(n_i, c), O''_k(n_i, c)) with a_c (marked
    where it was learned from all cameras' values pooled)."""
    cameras = sorted(values)
    fig, axes = plt.subplots(1, len(cameras), figsize=(4 * len(cameras), 3.2), squeeze=False)
    for ax, c in zip(axes[0], cameras, strict=True):
        ax.hist(values[c], bins=np.linspace(0, 1, 41), color="tab:blue")
        if c in fits:
            pooled = " (all cameras pooled)" if fits[c].get("source") == "pooled" else ""
            ax.axvline(fits[c]["a"], color="tab:red", label=f"a = {fits[c]['a']:.3f}{pooled}")
            ax.legend(loc="upper left")
        ax.set_yscale("log")
        ax.set_xlabel("IOU(O, O'')")
        ax.set_title(c)
    axes[0][0].set_ylabel("moves")
    return _save(fig, path)


_FEATURE_WORDS = {SYNCHRONOUS: "sync", SYNCHRONOUS_COVER: "cover", ARM_CONTACT: "arm"}


def _feature_label(name: str) -> str:
    """A feature set's ``BumpTable`` key as a short tick label: its cameras on one line
    (``B0 B2``; ``none`` for the empty set), each further feature on a line of its own."""
    features = sorted(features_of(name))
    cameras = [f.replace("camera", "B") for f in features if f not in _FEATURE_WORDS]
    words = [_FEATURE_WORDS[f] for f in _FEATURE_WORDS if f in features]
    return "\n".join([" ".join(cameras) or "none", *words])


def figure_6(p0: BumpTable, p1: BumpTable | None, path: Path) -> Path:
    """Fig. 6: P(Bump | B) for each feature set B, after babbling (P_0) and after reach
    practice (P_1)."""
    keys = sorted(set(p0.moves) | set(p1.moves if p1 else ()), key=lambda k: (k.count("+"), k))
    fig, ax = plt.subplots(figsize=(max(6, 1.1 * len(keys)), 3.5))
    x = np.arange(len(keys))
    tables = [("P0, after babbling", p0)] + ([("P1, after learning to reach", p1)] if p1 else [])
    width = 0.8 / len(tables)
    for n, (label, table) in enumerate(tables):
        p = [table.bumps.get(k, 0) / table.moves[k] if table.moves.get(k) else 0 for k in keys]
        bars = ax.bar(x + n * width, p, width, label=label)
        for bar, k in zip(bars, keys, strict=True):
            ax.annotate(
                str(table.moves.get(k, 0)),
                (bar.get_x() + bar.get_width() / 2, bar.get_height()),
                ha="center",
                va="bottom",
                fontsize=7,
            )
    ax.set_xticks(x + width * (len(tables) - 1) / 2, [_feature_label(k) for k in keys])
    ax.tick_params(axis="x", labelsize=8)
    ax.set_ylabel("P(Bump | B)")
    ax.set_ylim(0, 1.1)
    ax.legend()
    ax.set_title("P(Bump | B) (numbers: moves)")
    ax.set_xlabel(
        "B: the cameras c whose swept region G(e, c) meets the object (B0 = camera0, ...; "
        "none: no camera).\nsync: in all of them at one moment of the move; cover: then "
        f"over at least {COVER:.0%} of its silhouette in each; arm: the rest of the arm meets it",
        fontsize=8,
    )
    fig.tight_layout()
    return _save(fig, path)


def rate_bars(rows: dict[str, dict], title: str, path: Path) -> Path:
    """Figs. 8 and 9: success rates as perceived, by ground truth, and in the paper."""
    names = list(rows)
    fig, ax = plt.subplots(figsize=(max(5, 1.6 * len(names)), 3.5))
    x = np.arange(len(names))
    series = [("perceived", "tab:blue"), ("ground_truth", "tab:green"), ("paper", "tab:gray")]
    for n, (key, colour) in enumerate(series):
        values = []
        for name in names:
            entry = rows[name].get(key)
            value = entry if isinstance(entry, (int, float)) else (entry or {}).get("rate")
            values.append(np.nan if value is None else value)
        ax.bar(x + (n - 1) * 0.27, values, 0.27, label=key.replace("_", " "), color=colour)
    ax.set_xticks(x, names)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("rate")
    ax.set_title(title)
    ax.legend(fontsize=8)
    return _save(fig, path)
