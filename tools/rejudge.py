"""Logged reach trials judged again under other change thresholds, against the plant's.

Every edge record keeps the IOUs per camera at O'' and after the third move (``ious``,
``ious_after``), so the agent's Bump (eq. 8, ``learning.events.edge_bump``) can be judged
again offline with a camera's threshold taken away, or with the pooled one in its place
(``learning.events.camera_thresholds``), or with the thresholds the code installed now learns
from the babble's IOUs ("learned again"), without simulating. Prints, per threshold set, the
trials of Experiment 4 (full reach) and of a reach-avoid log (reach, avoid) whose judgement
matches the ground truth. An analysis for people: it reads ground truth.

    python tools/rejudge.py --babble exp2 --reach exp4 --reach-avoid exp5
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path

import numpy as np

from pps_drake.experiments.reach import outcome
from pps_drake.experiments.reach_avoid import judge_trial
from pps_drake.learning.events import camera_thresholds, edge_bump


def records(folder: Path) -> list[dict]:
    return [json.loads(line) for line in (folder / "trials.jsonl").read_text().splitlines()[1:]]


def bumps(edge: dict, thresholds: dict[str, float]) -> list[bool]:
    after = edge.get("ious_after") or [None] * len(edge["ious"])
    return [edge_bump(edge["ious"][k], after[k], thresholds) for k in range(len(edge["ious"]))]


def full_alike(trials: list[dict], thresholds: dict[str, float]) -> int:
    return sum(
        (outcome([bumps(e, thresholds)[0] for e in r["edges"]]) == "full")
        == (r["ground_truth"] == "full")
        for r in trials
    )


def reach_avoid_alike(trials: list[dict], thresholds: dict[str, float]) -> tuple[int, int]:
    judged = [(judge_trial([bumps(e, thresholds) for e in r["edges"]]), r) for r in trials]
    reach = sum(j["reach"] == r["ground_truth"]["reach"] for j, r in judged)
    avoid = sum(j["avoid"] == r["ground_truth"]["avoid"] for j, r in judged)
    return reach, avoid


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--babble", type=Path, required=True, help="the babble's --out folder")
    parser.add_argument("--reach", type=Path, help="Experiment 4's --out folder")
    parser.add_argument("--reach-avoid", type=Path, help="a reach-avoid --out folder")
    args = parser.parse_args()
    babble = records(args.babble)
    own = json.loads((args.babble / "results.json").read_text())["thresholds"]
    cameras = sorted(babble[0]["ious"][0])
    values = [r["ious"][0][c] for r in babble for c in cameras if r["ious"][0][c] is not None]
    # The pooled threshold, as camera_thresholds gives a camera whose own values are empty.
    pooled = camera_thresholds({"pooled": np.array(values), "empty": np.array([])})[0]["empty"]
    # The thresholds this code learns from the same IOUs (a change to the rule, judged on
    # trials logged before it).
    per_camera = {
        c: np.array([r["ious"][0][c] for r in babble if r["ious"][0][c] is not None])
        for c in cameras
    }
    learned = camera_thresholds(per_camera)[0]
    sets = {
        "all own": dict(own),
        "learned again": learned,
        "all pooled": {c: pooled for c in cameras},
    }
    for n in range(1, len(cameras)):
        for kept in itertools.combinations(cameras, n):
            name = "+".join(kept)
            sets[f"{name} only"] = {c: own[c] for c in kept if c in own}
            sets[f"{name} own, others pooled"] = {
                c: own.get(c, pooled) if c in kept else pooled for c in cameras
            }
    reach = records(args.reach) if args.reach else None
    reach_avoid = records(args.reach_avoid) if args.reach_avoid else None
    print(
        f"pooled threshold {pooled:.3f}; own "
        + ", ".join(f"{c} {a:.3f}" for c, a in own.items())
        + "; learned again "
        + ", ".join(f"{c} {a:.3f}" for c, a in learned.items())
    )
    for name, thresholds in sets.items():
        line = f"{name:36s}"
        if reach is not None:
            line += f"  Exp 4 full {full_alike(reach, thresholds)}/{len(reach)}"
        if reach_avoid is not None:
            r, a = reach_avoid_alike(reach_avoid, thresholds)
            line += f"  reach {r}/{len(reach_avoid)}  avoid {a}/{len(reach_avoid)}"
        print(line)


if __name__ == "__main__":
    main()
