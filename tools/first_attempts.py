"""How each grasp trial's first final-edge attempt ended, from a grasp experiment's log.

For the trials of one method (``closed-loop`` by default) of a ``grasp`` log, each first
attempt is put in one class: a grasp; the reflex closed on the block without holding it (a
Palmar bump: with the opening across the block's short side, or along its long side); the
reflex closed on nothing the target; the block pushed from its place before the beam broke
(the agent's "target moved"); the fingers pressed shut without the reflex; the hand near the
goal or out of looks with the beam whole (a miss); the hand unseen or led astray; no plan.
The classes come from the agent's own account of the attempt (``attempts``, the servo's
trace) and, for the first attempt that ended the trial, the experimenter's ground truth. An
analysis for people: it reads ground truth.

    python tools/first_attempts.py exp2/trials.jsonl [--method closed-loop]
"""

from __future__ import annotations

import argparse
import collections
import json

from pps_drake.experiments.results import read_trials

ACROSS_DEG = 45.0  # the opening's angle to the block's short side beyond which it lies along


def first_attempt_class(record: dict) -> str:
    """The class of the trial's first final-edge attempt (the module's docstring)."""
    if not record.get("plan"):
        return "no plan"
    attempts = record.get("attempts") or []
    truth = record["truth"]
    if attempts:  # the first attempt ended without the reflex
        why = attempts[0]["why"]
        return {
            "target moved": "pushed before the beam broke",
            "hand closed": "fingers pressed shut, no reflex",
            "near": "missed: at the goal, beam whole",
            "looks": "missed: out of looks, beam whole",
            "hand unseen": "hand unseen",
            "astray": "led astray by the local models",
        }.get(why, f"ended: {why}")
    if truth["grasp"]:
        return "grasp"
    closures = truth.get("closures") or []
    if truth.get("palmar_bump"):  # the reflex closed with the target in the beam
        angle = truth.get("opening_to_short_side_deg")
        side = "along its long side" if angle is not None and angle > ACROSS_DEG else "across it"
        return f"closed on the block, not held (opening {side})"
    if any(c["by"] for c in closures):
        return "closed on something else in the beam"
    if closures:
        return "closed on air"
    return "no closure, beam whole"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("trials", help="a grasp experiment's trials.jsonl")
    parser.add_argument("--method", default="closed-loop")
    parser.add_argument("--json", action="store_true", help="each trial's class as JSON")
    args = parser.parse_args()
    records = [r for r in read_trials(args.trials) if r.get("method") == args.method]
    classes = {int(r["trial"]): first_attempt_class(r) for r in records}
    if args.json:
        print(json.dumps(classes, indent=1))
        return
    counts = collections.Counter(classes.values())
    print(f"{args.method}: {len(records)} trials, first attempts")
    for name, n in counts.most_common():
        trials = [t for t, c in classes.items() if c == name]
        print(f"  {n:>3}  {name}  (trials {', '.join(map(str, trials[:12]))}"
              f"{' ...' if len(trials) > 12 else ''})")  # fmt: skip


if __name__ == "__main__":
    main()
