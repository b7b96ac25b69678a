"""Whether a scenario's sampled graph lets a plan start: its connected components at several
seeds, and the start node (the node nearest the scenario's initial arm configuration) by
the nearest-node rule and by the largest-component rule (``PpsGraph.nearest_connected_node``).

It samples only the graph's nodes and edges (``graph.build.sample_topology``, the build's
first stage, with Drake's collision checker); no percept is rendered.

    python tools/graph_starts.py --scenario grasp --seeds 1-10
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from pps_drake.graph.build import for_scenario, sample_topology
from pps_drake.graph.pps_graph import PpsGraph
from pps_drake.workcell.scenario import LoadScenario


def seed_range(text: str) -> list[int]:
    """``"1-10"`` or ``"1,4,9"`` as a list of seeds."""
    if "-" in text:
        first, last = map(int, text.split("-"))
        return list(range(first, last + 1))
    return [int(s) for s in text.split(",")]


def starts(scenario_name: str, seed: int, nodes: int | None, jobs: int) -> dict:
    scenario = LoadScenario(scenario_name)
    settings = for_scenario(scenario, seed=seed, nodes=nodes)
    clock = time.perf_counter()
    q, edges, dropped, _ = sample_topology(scenario, settings, jobs)
    graph = PpsGraph(q, edges, {}, None)
    q0 = np.array(scenario.initial_arm_position)
    nearest = int(np.argmin(np.linalg.norm(q - q0, axis=1)))
    start = graph.nearest_connected_node(q0)
    components = graph.components()
    return {
        "seed": seed,
        "nodes": graph.num_nodes,
        "edges": graph.num_edges,
        "dropped": dropped,
        "components": len(components),
        "largest_component": len(components[0]),
        "nearest_node": nearest,
        "nearest_node_edges": len(graph.out_edges(nearest)),
        "nearest_in_largest": bool(nearest in set(components[0].tolist())),
        "start_node": start,
        "start_node_edges": len(graph.out_edges(start)),
        "start_distance_rad": float(np.linalg.norm(q[start] - q0)),
        "seconds": round(time.perf_counter() - clock, 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="grasp")
    parser.add_argument("--seeds", default="1-10", help="a range 1-10 or a list 1,4,9")
    parser.add_argument("--nodes", type=int, help="default the scenario's")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    rows = [starts(args.scenario, s, args.nodes, args.jobs) for s in seed_range(args.seeds)]
    if args.json:
        print(json.dumps(rows, indent=1))
        return
    for r in rows:
        print(
            f"seed {r['seed']:>4}: {r['components']:>3} components, largest "
            f"{r['largest_component']} of {r['nodes']}; nearest node {r['nearest_node']} "
            f"({r['nearest_node_edges']} edges, in largest: {r['nearest_in_largest']}); start "
            f"{r['start_node']} ({r['start_node_edges']} edges, {r['start_distance_rad']:.2f} "
            f"rad away); {r['seconds']} s"
        )


if __name__ == "__main__":
    main()
