"""How near each reach-avoid trial's final edge came to its target, from the trial log.

For every trial of a reach-avoid log (Experiment 5 or 6) the experimenter measures, with
the robot's and the target's collision geometry, the smallest signed distance between the
arm and the target along the planned final edge (negative: the move passes through where
the target stood). Failed reaches are sorted by what happened: an earlier edge moved the
target; the final edge meets it but moved it less than the ground truth counts; it passed
within ``--near`` of it; it passed farther away; no plan. Beside them, how many metres one
pixel spans at the target in each camera. An analysis for people: it reads ground truth.

    python tools/final_edge_clearance.py --trials exp6/trials.jsonl --graph sampled.h5
"""

from __future__ import annotations

import argparse
import collections
import json
import logging

import numpy as np

from pps_drake.experiments.common import setting_for
from pps_drake.graph.store import load_graph
from pps_drake.learning.features import SYNCHRONOUS, SYNCHRONOUS_COVER
from pps_drake.workcell.experimenter import edges_clearance
from pps_drake.workcell.scenario import LoadScenario, ObjectPlacement, Scenario


def pixel_size(scenario: Scenario, p_WO) -> dict[str, float]:
    """Metres one pixel spans at world point p_WO, per camera (pinhole, focal length in
    pixels)."""
    sizes = {}
    for name, camera in scenario.cameras.items():
        distance = np.linalg.norm(camera.X_PB.GetDeterministicValue().translation() - p_WO)
        sizes[name] = float(distance / camera.focal_y())
    return sizes


def failure(record: dict, clearance: float | None, near: float) -> str:
    """What kind of failed reach the record is."""
    moved = [edge["moved"][0] for edge in record["edges"]]
    if not record["plan"]:
        return "no plan"
    if any(moved[:-1]):
        return "earlier edge moved the target"
    if clearance < 0:
        return "final edge meets it, moved less than the ground-truth threshold"
    if clearance <= near:
        return f"final edge passes within {100 * near:.0f} cm"
    return "final edge passes farther"


def cue(features) -> str:
    features = features or []
    if SYNCHRONOUS_COVER in features:
        return "synchronous cover"
    return "synchronous" if SYNCHRONOUS in features else "B only"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", required=True, help="a reach-avoid trials.jsonl")
    parser.add_argument("--graph", required=True, help="the graph the trials ran in")
    parser.add_argument("--near", type=float, default=0.02, help="m (default 0.02)")
    args = parser.parse_args()
    logging.getLogger("drake").setLevel(logging.WARNING)  # one line per checker built
    graph = load_graph(args.graph)
    lines = [json.loads(line) for line in open(args.trials) if line.strip()]
    if lines[0]["header"]["graph"] != graph.digest():
        raise SystemExit(f"{args.trials} was run in another graph than {args.graph}")
    scenario = setting_for(graph, LoadScenario("reach")).scenario
    hits, kinds, by_object = [], collections.Counter(), collections.Counter()
    for record in lines[1:]:
        target = record["target"]
        x, y, yaw = record["placements"][target]
        placement = ObjectPlacement(x=x, y=y, yaw=yaw)
        clearance = None
        if record["plan"]:
            final = graph.edges[record["plan"][-1]]
            clearance = float(edges_clearance(scenario, graph.q, final, target, placement)[0])
        reached = record["ground_truth"]["reach"]
        row = {
            "environment": record["environment"],
            "role": record["role"],
            "target": target,
            "reach": reached,
            "clearance_cm": None if clearance is None else round(100 * clearance, 1),
            "final_cue": cue(record["plan_info"].get("final_features")),
        }
        if reached:
            hits.append(clearance)
        else:
            row["failure"] = failure(record, clearance, args.near)
            kinds[row["failure"]] += 1
            by_object[target] += 1
        print(json.dumps(row), flush=True)
    failures = sum(kinds.values())
    print(f"reaches: {len(hits)}, final-edge clearance (cm) min / median / max:", end=" ")
    print(" / ".join(f"{100 * v:.1f}" for v in np.percentile(hits, [0, 50, 100])))
    print(f"failed reaches: {failures} ({dict(by_object)})")
    for kind, count in kinds.most_common():
        print(f"  {kind}: {count}")
    xy = np.mean([r["placements"][r["target"]][:2] for r in lines[1:]], axis=0)
    table_point = np.r_[xy, scenario.table_top_height]
    sizes = ", ".join(f"{c} {100 * s:.2f}" for c, s in pixel_size(scenario, table_point).items())
    print(f"one pixel at the mean target placement (cm): {sizes}")


if __name__ == "__main__":
    main()
