"""How each carry-and-place trial ended, from a ``grasp-place`` log (Experiment 3, ours).

Each trial is put in one class: no grasp perceived, no mark seen, another reason the agent
did not carry, dropped on the way, placed, or let go off the mark (on its side, still
moving, or upright but beyond the tolerance). Beside the classes: the agent's judgement of
the place against ground truth (a confusion table over the trials that carried), the
block's lean at the grasp and at the end of the lowering, and, for the carries that came
down upright, where the block stood at the end of the lowering against the mark's centre,
split along the camera's direction and across it. An analysis for people: it reads ground
truth and the experimenter's camera position.

    python tools/place_outcomes.py exp3/trials.jsonl [more logs ...]
"""

from __future__ import annotations

import argparse
import collections

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw

from pps_drake.experiments.results import read_trials
from pps_drake.workcell.scenario import LoadScenario

UPRIGHT_LOWERED = 20.0  # degrees: a carry that came down with the block this near upright


def pose(values) -> RigidTransform:
    return RigidTransform(RollPitchYaw(values[3:]), values[:3])


def lean(values) -> float:
    """Degrees from upright of a logged pose."""
    z = RollPitchYaw(values[3:]).ToRotationMatrix().matrix()[2, 2]
    return float(np.degrees(np.arccos(np.clip(z, -1.0, 1.0))))


def outcome(record: dict) -> str:
    """The trial's class (the module's docstring)."""
    truth, place = record["truth"], record.get("place") or {}
    if not truth["carried"]:
        return place.get("why") or "no carry"
    if truth["dropped"]:
        return "dropped on the way"
    if truth["place"]:
        return "placed"
    if truth["place_tilt_deg"] > 10:
        return "let go: on its side or tilted"
    return "let go: upright, off the mark or moving"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("logs", nargs="+", help="grasp-place trials.jsonl files")
    args = parser.parse_args()
    records = [r for path in args.logs for r in read_trials(path)]
    camera = LoadScenario("grasp").cameras["camera0"].X_PB.GetDeterministicValue()
    toward = np.asarray(camera.translation())[:2]
    classes = collections.Counter(outcome(r) for r in records)
    print(f"{len(records)} trials")
    for name, n in classes.most_common():
        print(f"  {n:4d}  {name}")
    carried = [r for r in records if r["truth"]["carried"]]
    table = collections.Counter(
        (bool(r["truth"]["place"]), bool((r.get("place") or {}).get("perceived_place")))
        for r in carried
    )
    print(f"the agent's place against ground truth, over the {len(carried)} carries:")
    for truth in (True, False):
        yes, no = (table[truth, seen] for seen in (True, False))
        name = "placed" if truth else "not"
        print(f"  truth {name:7s}  perceived placed {yes:3d}, not {no:3d}")
    grasped = [r for r in carried if r["truth"]["grasp"]]
    at_grasp = np.array([lean(r["truth"]["pose_arrived"]) for r in grasped])
    if len(at_grasp):
        print(
            f"the block's lean at the grasp, {len(at_grasp)} carried grasps: median "
            f"{np.median(at_grasp):.0f} deg, over 20 deg in {(at_grasp > 20).sum()}"
        )
    offsets = []
    for r in grasped:
        truth = r["truth"]
        if truth["dropped"] or lean(truth["pose_lowered"]) > UPRIGHT_LOWERED:
            continue
        centre = pose(truth["pose_lowered"]) @ np.array([0.0, 0.0, 0.03])
        mark = np.asarray(truth["mark_end"][:2])
        along = (toward - mark) / np.linalg.norm(toward - mark)
        gap = centre[:2] - mark
        offsets.append((gap @ along, gap @ np.array([-along[1], along[0]])))
    if offsets:
        o = 100 * np.array(offsets)
        print(
            f"{len(o)} carries came down upright: the block's centre from the mark's, median "
            f"{np.median(o[:, 0]):.1f} cm towards the camera and {np.median(o[:, 1]):.1f} cm "
            f"across (quartiles {np.percentile(o[:, 0], 25):.1f}-{np.percentile(o[:, 0], 75):.1f} "
            f"and {np.percentile(o[:, 1], 25):.1f}-{np.percentile(o[:, 1], 75):.1f})"
        )


if __name__ == "__main__":
    main()
