"""How the grasp trials' final moves met the block, from a grasp experiment's trial log.

For every trial of a ``grasp-reach``, ``grasp-openness`` or ``grasp`` log the experimenter
measures, with the robot's and the block's collision geometry (the block held still where
it stood), the smallest signed distance between the arm and the block along the final
move (n_p to n_f, or to the off-graph q of eq. 4), and sorts the trials by method and
outcome: a final move that passes through where the block stood but left it within the
ground truth's 1 cm / 8° (a touch), one that passes within ``--near`` of it, one that
passes farther, no plan. An analysis for people: it reads ground truth.

    python tools/grasp_final_edges.py --trials exp2/trials.jsonl --graph grasp.h5
"""

from __future__ import annotations

import argparse
import collections
import logging

import numpy as np

from pps_drake.experiments.results import read_trials
from pps_drake.graph.store import load_graph
from pps_drake.workcell.experimenter import edges_clearance
from pps_drake.workcell.scenario import LoadScenario, LoadScenarioText, ObjectPlacement


def final_clearance(scenario, q: np.ndarray, record: dict, target: str) -> float | None:
    """Signed distance (m) between the arm and the target along the trial's final move."""
    plan = record.get("plan")
    if not plan:
        return None
    q_p = q[plan["path"][-1]]
    q_f = np.array(plan["q_final"]) if plan.get("q_final") is not None else q[plan["n_f"]]
    placement = ObjectPlacement(*record["placement"])
    moves = np.array([q_p, q_f])
    return float(edges_clearance(scenario, moves, np.array([[0, 1]]), target, placement)[0])


def kind(record: dict, clearance: float | None, near: float) -> str:
    truth = record["truth"]
    if truth["grasp"]:
        return "grasp"
    if truth["palmar_bump"]:
        return "palmar bump"
    if truth["reach"]:
        return "bump"
    if clearance is None:
        return "miss: no plan"
    if clearance <= 0:
        return "miss: touched, moved < 1 cm / 8°"
    return "miss: passed within near" if clearance <= near else "miss: passed farther"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", required=True, help="trials.jsonl of a grasp experiment")
    parser.add_argument("--graph", required=True, help="the graph file the trials used")
    parser.add_argument("--near", type=float, default=0.02, help="m (default 0.02)")
    parser.add_argument(
        "--scenario", default="grasp", help="the trials' scenario: its first object is the target"
    )
    args = parser.parse_args()
    logging.getLogger("drake").setLevel(logging.WARNING)
    graph = load_graph(args.graph, verify=False)
    scenario = LoadScenarioText(graph.info.scenario_yaml, source=f"{args.graph} scenario")
    scenario.objects = LoadScenario(args.scenario).objects
    target = next(iter(scenario.objects))
    counts: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    clearances = collections.defaultdict(list)
    for record in read_trials(args.trials):
        clearance = final_clearance(scenario, graph.q, record, target)
        method = record.get("method", "baseline")
        if "opening_percent" in record:
            method = f"{record['opening_percent']}% open"
        counts[method][kind(record, clearance, args.near)] += 1
        if clearance is not None:
            clearances[method].append(clearance)
    for method, counter in counts.items():
        total = sum(counter.values())
        c = np.array(clearances[method])
        spread = f"median {np.median(c):+.3f} m" if len(c) else "no plans"
        print(f"{method}: {total} trials; final-move clearance {spread}")
        for name, n in sorted(counter.items()):
            print(f"  {name:<36} {n:>4}")


if __name__ == "__main__":
    main()
