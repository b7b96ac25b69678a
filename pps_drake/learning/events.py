"""Unusual events: thresholds on persistent change and the Bump criterion (reach paper
§II.C–D, eqs. 3–8, Fig. 5)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

# The least spread a cluster's normal fit is given: the IOU of a silhouette of a hundred
# pixels (the objects show 20-200 at 160x120) moves in steps of 0.01, so a common cluster
# of identical values (an object alone and at rest, every IOU 1.0 after the edge
# tolerance) says nothing finer than two of those steps about how far a still object's IOU
# strays when another object or the arm covers part of it. With the floor at 0.001 such a
# babble learned thresholds of 0.993, and a still obstacle at IOU 0.96-0.99 beside a pushed
# target counted as bumped (development seed 3).
SIGMA_FLOOR = 0.02
# Two clusters count as separate modes when Ashman's D = √2 |μ1 − μ2| / √(σ1² + σ2²) > 4
# (2-means splits a single normal sample into halves with D ≈ 2.7);
# below that the "rare cluster" is only the tail of noise around IOU ≈ 1.
MIN_SEPARATION = 4.0
# The reach cameras' common cluster is clipped at 4 of its standard deviations: a babble's
# still objects give IOUs of 0.99 and over, while 2-means may put a push's 0.8 among them,
# and the threshold then falls to half way (camera0 at development seed 4: the babble's
# pushes at IOU 0.80 and 0.85 in the common cluster, a_c 0.51, and in Experiment 4 a 1.8 cm
# push with a 16° turn, IOU 0.77, went unseen; clipped, a_c is 0.96).
CLIP_SIGMA = 4.0


@dataclass(frozen=True)
class NormalFit:
    mean: float
    std: float
    count: int


def two_clusters(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Splits 1D values into a low and a high cluster by 2-means (Lloyd's iterations from
    the extremes; deterministic). Either may be empty when all values are equal."""
    values = np.asarray(values, dtype=float)
    if values.size == 0 or values.min() == values.max():
        return values[:0], values
    low, high = values.min(), values.max()
    for _ in range(100):
        split = (low + high) / 2
        is_low = values <= split
        new_low, new_high = values[is_low].mean(), values[~is_low].mean()
        if new_low == low and new_high == high:
            break
        low, high = new_low, new_high
    return values[values <= (low + high) / 2], values[values > (low + high) / 2]


def fit_normal(values: np.ndarray) -> NormalFit:
    values = np.asarray(values, dtype=float)
    return NormalFit(float(values.mean()), max(float(values.std()), SIGMA_FLOOR), int(values.size))


def equal_z_threshold(
    values: np.ndarray, clip: float | None = None
) -> tuple[float, NormalFit, NormalFit]:
    """The threshold a_c of Fig. 5: the IOU value with the same absolute z-score for the
    normal fit of the rare low cluster and of the common high cluster,
    a = (μ_low σ_high + μ_high σ_low) / (σ_low + σ_high). With ``clip``, once the values
    are found to form two separate clusters, values more than ``clip`` standard deviations
    below the common cluster's mean are moved to the rare one and the common cluster fitted
    again, until none is (``sigma_clipped``). Returns (a, low fit, high fit); raises
    ValueError when the values do not form two separate clusters."""
    low, high = two_clusters(values)
    if low.size == 0 or high.size == 0:
        raise ValueError("the IOU values form a single cluster; no threshold can be learned yet")
    lo, hi = fit_normal(low), fit_normal(high)
    separation = np.sqrt(2) * abs(hi.mean - lo.mean) / np.hypot(lo.std, hi.std)
    if separation <= MIN_SEPARATION:
        raise ValueError(
            f"the IOU values are not bimodal (Ashman's D = {separation:.2f} <= {MIN_SEPARATION}); "
            "no threshold can be learned yet"
        )
    if clip is not None:  # two modes, as 2-means found them; the common one's fit refined
        low, high = sigma_clipped(low, high, clip)
        lo, hi = fit_normal(low), fit_normal(high)
    a = (lo.mean * hi.std + hi.mean * lo.std) / (lo.std + hi.std)
    return float(a), lo, hi


def sigma_clipped(low: np.ndarray, high: np.ndarray, clip: float) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) with the values of the common high cluster that lie more than ``clip``
    standard deviations (``fit_normal``'s, floored) below its mean moved to the low one,
    its fit repeated until none does: the common cluster is a still object's IOU, and a
    push that left IOU 0.8 is not its noise."""
    low, high = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
    while high.size:
        fit = fit_normal(high)
        out = high < fit.mean - clip * fit.std
        if not out.any():
            break
        low, high = np.r_[low, high[out]], high[~out]
    return low, high


def persistent_change(iou_value: float | None, threshold: float) -> bool:
    """A_c ≡ [IOU(O_k(n_i, c), O''_k(n_i, c)) < a_c] (eq. 8); false when the IOU is undefined
    (the object is seen in neither observation)."""
    return iou_value is not None and iou_value < threshold


def is_bump(ious: Mapping[str, float | None], thresholds: Mapping[str, float]) -> bool:
    """Bump ≡ A_1 ∨ A_2 ∨ A_3 (eq. 8), over the cameras that have a threshold."""
    return any(persistent_change(ious.get(c), a) for c, a in thresholds.items())


def edge_bump(
    ious: Mapping[str, float | None],
    ious_after: Mapping[str, float | None] | None,
    thresholds: Mapping[str, float],
) -> bool:
    """The Bump of an edge's forward-back-forward traversal: eq. 8 over IOU(O, O'') at n_i,
    or over IOU(O'', O''') where the look after the third move finds the object changed
    (``ious_after``; None for a record without that look)."""
    return is_bump(ious, thresholds) or is_bump(ious_after or {}, thresholds)


def camera_thresholds(
    values: Mapping[str, np.ndarray],
) -> tuple[dict[str, float], dict[str, dict], dict[str, str]]:
    """a_c for each camera by the equal-z rule of Fig. 5 on that camera's IOU values, the
    common cluster sigma-clipped (CLIP_SIGMA).

    A camera whose own values do not separate (a babble of a few dozen moves sees a Bump in
    it only a handful of times) takes the threshold fitted to every camera's values pooled:
    the same IOU of the same objects' silhouettes seen from the other viewpoints, whose
    views of the same few Bumps fill the low cluster. Without any threshold a camera could
    not see a Bump at all, and a reach seen only there would go unnoticed; it stays
    without one when the pooled values do not separate either. Returns (thresholds, fits,
    reasons), in camera order: each fit holds ``a``, the ``low`` and ``high`` clusters and
    ``source`` ("own" or "pooled"); ``reasons`` says why a camera's own values gave no
    threshold (and the pooled ones, where they gave none either).
    """
    thresholds: dict[str, float] = {}
    fits: dict[str, dict] = {}
    reasons: dict[str, str] = {}
    for camera in sorted(values):
        try:
            a, low, high = equal_z_threshold(values[camera], CLIP_SIGMA)
        except ValueError as e:
            reasons[camera] = str(e)
            continue
        thresholds[camera] = a
        fits[camera] = {"a": a, "low": vars(low), "high": vars(high), "source": "own"}
    if reasons:
        pooled = np.concatenate([np.asarray(values[c], dtype=float) for c in sorted(values)])
        try:
            a, low, high = equal_z_threshold(pooled, CLIP_SIGMA)
        except ValueError as e:
            reasons = {camera: f"{why}; all cameras pooled: {e}" for camera, why in reasons.items()}
        else:
            for camera in reasons:
                thresholds[camera] = a
                fits[camera] = {"a": a, "low": vars(low), "high": vars(high), "source": "pooled"}
    return dict(sorted(thresholds.items())), dict(sorted(fits.items())), reasons
