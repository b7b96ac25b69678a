"""What grasp trials add up to (grasp paper §VI, Figs. 3-5): each record's grasp, reach and
Palmar bump as the agent perceived them beside ground truth, the first attempt and the
attempts used, the landing error of the planned final moves, and the change thresholds
the practice learns."""

from __future__ import annotations

import numpy as np

from pps_drake.agent.methods import BY_NAME, GRASP_METHODS
from pps_drake.agent.servo import RETRIES
from pps_drake.experiments.results import (
    clustered,
    judged,
    judged_by_cluster,
    metric,
)
from pps_drake.learning.events import equal_z_threshold, persistent_change

SHIFT_FLOOR = 0.05  # scaled pixels added before the logarithm of a centre's shift


def perceived(record: dict, threshold: float | None, shift: float | None = None) -> dict:
    """The trial's outcome as the agent perceived it: a grasp (the hand closed and the
    object followed it), a reach (a persistent change in the target's percept: eq. 8's rule
    with its camera's a_c, or its centre moved more than the learned ``shift``; or a grasp;
    without either threshold, only a grasp)."""
    grasp = bool(record.get("perceived_grasp"))
    changed = threshold is not None and persistent_change(record.get("end_iou"), threshold)
    moved = shift is not None and (record.get("end_shift") or 0.0) > shift
    return {"grasp": grasp, "reach": bool(grasp or changed or moved)}


# The final move fixed at planning (not the agent's servo).
PLANNED_FINAL = tuple(m.name for m in GRASP_METHODS if m.final_move != "servo")


def landing_summary(records: list[dict]) -> dict:
    """The experimenter's landing error of the trials that planned a final move
    (``grasp_trial._landing``): the median and quartiles (cm) from the fingertips at the
    final configuration to the target's centre, in 3D and from above."""
    rows = [r["truth"] for r in records if "landing_error_cm" in r["truth"]]
    out: dict = {"n": len(rows)}
    for name, key in (("3d", "landing_error_cm"), ("xy", "landing_error_xy_cm")):
        values = [t[key] for t in rows]
        q25, q50, q75 = (
            (float(v) for v in np.percentile(values, [25, 50, 75])) if rows else [None] * 3
        )
        out[name] = {"median": q50, "quartiles": None if q25 is None else [q25, q75]}
    return out


def rates(
    records: list[dict], thresholds: tuple, paper: dict, clusters: tuple[list, str] | None = None
) -> dict:
    """Reach, grasp and Palmar bump over ``records``; with ``clusters`` (one cluster per
    record, and the clusters' name), each with its cluster interval as well."""
    n = len(records)
    truth = [r["truth"] for r in records]
    seen = [perceived(r, *thresholds) for r in records]

    def rate(key: str) -> dict:
        t, s = [x[key] for x in truth], [x[key] for x in seen]
        if clusters is None:
            return judged(t, s, paper[key])
        return judged_by_cluster(t, s, *clusters, paper[key])

    bumps = [t["palmar_bump"] for t in truth]
    # The agent has no percept of a Palmar bump of its own: ground truth only.
    palmar = metric(sum(bumps), n, paper=paper["palmar_bump"])
    if clusters is not None:
        palmar["ground_truth"] = clustered(palmar["ground_truth"], bumps, *clusters)
    return {"reach": rate("reach"), "grasp": rate("grasp"), "palmar_bump": palmar}


def attempts_used(record: dict) -> int:
    """The final-edge attempts a trial made: one, and one more for each that ended without
    the reflex holding (``closed-loop``'s ``attempts``, its method's ``retries`` more at most)."""
    failed = len(record.get("attempts") or [])
    method = BY_NAME.get(record.get("method"))
    return min(failed + 1, (RETRIES if method is None else method.retries) + 1)


def first_attempt(records: list[dict], thresholds: tuple) -> dict:
    """A grasp on the first final-edge attempt, both ways: a grasp with no attempt before
    it ended without the reflex. The paper's methods make one attempt (it equals their
    ``grasp``); the paper gives no number of its own for it."""
    first = [not r.get("attempts") for r in records]
    truth = [r["truth"]["grasp"] and f for r, f in zip(records, first, strict=True)]
    seen = [perceived(r, *thresholds)["grasp"] and f for r, f in zip(records, first, strict=True)]
    return judged(truth, seen, None)


def attempts_summary(records: list[dict]) -> dict:
    """How many final-edge attempts the trials made: the count of trials at each number,
    and the mean."""
    used = [attempts_used(r) for r in records]
    return {
        "trials_by_attempts": {str(k): used.count(k) for k in range(1, RETRIES + 2)},
        "mean": float(np.mean(used)) if used else None,
        "n": len(used),
    }


def practice_threshold(records: list[dict]) -> tuple[float | None, str]:
    """a_c from the practice's IOUs (eq. 8's rule): the target before and after each reach,
    and the two looks at it before each reach, which no move can have changed (they make
    the unchanged cluster when most reaches move the target)."""
    looks = [r.get(key) for r in records for key in ("end_iou", "start_iou")]
    ious = np.array([v for v in looks if v is not None])
    try:
        a, low, high = equal_z_threshold(ious)
    except ValueError as e:
        return None, str(e)
    return (
        a,
        f"low cluster {low.mean:.2f} ± {low.std:.2f} (n={low.count}), "
        f"high {high.mean:.2f} ± {high.std:.2f} (n={high.count})",
    )


def practice_shift(records: list[dict]) -> tuple[float | None, str]:
    """The centre's shift (scaled pixels) beyond which the target has moved, by the same
    rule over the logarithms of the practice's shifts: the two looks before each reach
    (noise alone) and the first look against the last (noise, or a move)."""
    looks = [r.get(key) for r in records for key in ("end_shift", "start_shift")]
    shifts = np.array([v for v in looks if v is not None])
    try:
        a, low, high = equal_z_threshold(np.log(shifts + SHIFT_FLOOR))
    except ValueError as e:
        return None, str(e).replace("IOU values", "centre shifts")
    return (
        float(np.exp(a) - SHIFT_FLOOR),
        f"log shifts: low {low.mean:.2f} ± {low.std:.2f} (n={low.count}), "
        f"high {high.mean:.2f} ± {high.std:.2f} (n={high.count})",
    )


MOTION = ("duration_s", "path_rad", "stops")


def motion_summary(records: list[dict]) -> dict:
    """The experimenter's measures of the arm's motion from its first move to the grasp or
    the final move's end (``grasp_trial._Watcher.motion``), over the trials that planned
    one: per measure, the median, quartiles and n."""
    rows = [r["truth"]["motion"] for r in records if r["truth"].get("motion")]
    out = {}
    for key in MOTION:
        values = [m[key] for m in rows if m.get(key) is not None]
        q25, q50, q75 = np.percentile(values, [25, 50, 75]) if values else (None,) * 3
        out[key] = {
            "n": len(values),
            "median": None if q50 is None else float(q50),
            "quartiles": None if q25 is None else [float(q25), float(q75)],
        }
    return out
