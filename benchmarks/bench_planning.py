"""Time of one reach-avoid plan in a PPS Graph (reach paper §II.F–I, eqs. 9–15).

The agent's planning step (``planning.reach_avoid.plan_reach``) as a trial runs it at n_1:
the feature set B of every edge for the target (eq. 9 and its synchronous refinements),
E*, the synchronous cover of E*, the D features and P(Bump | D) of every edge for the
target and the obstacle (eqs. 10–11), and T* (eq. 15). The two objects are stand-ins
drawn from the graph itself: in each camera a disc where the gripper is seen at a randomly
chosen node (the target) and at another one (the obstacle), so that some edges meet them
as real objects on the table would. The agent file must hold a Naive Bayes model (the
agent after Experiment 4).

Run by hand: ``python benchmarks/bench_planning.py --graph G.h5 --agent A.json [--plans N]
[--json FILE]``. Prints seconds per plan (the first one, which warms caches, timed apart;
the swept regions' index is built before it) and the peak memory a plan allocates
(tracemalloc, beyond the loaded graph); ``--json`` writes them as ``seconds_per_plan``,
``first_plan_seconds`` and ``peak_bytes``.
"""

from __future__ import annotations

import argparse
import json
import time
import tracemalloc
from pathlib import Path

import networkx as nx
import numpy as np

from pps_drake.agent.knowledge import load_knowledge
from pps_drake.experiments.common import setting_for
from pps_drake.graph.pps_graph import PpsGraph
from pps_drake.graph.store import load_graph
from pps_drake.learning.edge_index import EdgeIndex
from pps_drake.planning.reach_avoid import plan_reach
from pps_drake.workcell.experimenter import stand_in_views

RADIUS = 4  # px: about the green cube's size in these cameras


def disc_views(graph: PpsGraph, node: int) -> dict[str, np.ndarray]:
    """A disc of RADIUS px where the gripper is seen at ``node`` (``stand_in_views``)."""
    return stand_in_views(graph, node, RADIUS)


def measure(
    graph: PpsGraph,
    knowledge,
    plans: int,
    seed: int,
    index: EdgeIndex | None = None,
    edges: np.ndarray | None = None,
    nodes: int | None = None,
) -> dict:
    """Times ``plans`` reach-avoid plans (``planning.reach_avoid.plan_reach``, as the agent
    plans) at the graph's home node after a first one, with random stand-in objects
    (``disc_views``), and the peak memory one more plan allocates. ``index``, ``edges`` and
    ``nodes`` replace the graph's own (run.py's synthetic larger graphs); the stand-ins
    and home still come from ``graph``."""
    index = index or EdgeIndex.of(graph)
    edges = graph.edges if edges is None else edges
    nodes = nodes or graph.num_nodes
    topology = nx.DiGraph()
    topology.add_nodes_from(range(nodes))
    topology.add_edges_from((int(i), int(j), {"e": e}) for e, (i, j) in enumerate(edges))
    home = setting_for(graph).home
    cameras = knowledge.cameras or sorted(graph.cameras)
    rng = np.random.default_rng(seed)
    seen = [
        n for n in range(graph.num_nodes) if all(p.gripper[n].any() for p in graph.cameras.values())
    ]

    def plan() -> tuple[float, int]:
        target, obstacle = rng.choice(seen, 2, replace=False)
        objects = [disc_views(graph, target), disc_views(graph, obstacle)]
        start = time.perf_counter()
        result = plan_reach(
            index,
            topology,
            edges,
            home,
            objects,
            knowledge.bump_table,
            knowledge.naive_bayes,
            cameras,
        )
        return time.perf_counter() - start, len(result.trajectory)

    first, _ = plan()
    timed = [plan() for _ in range(plans)]
    tracemalloc.start()  # apart from the timed plans: tracing slows every allocation
    try:
        plan()
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    return {
        "nodes": nodes,
        "edges": len(edges),
        "first_plan_seconds": first,
        "seconds_per_plan": float(np.mean([t for t, _ in timed])),
        "peak_bytes": int(peak),
        "mean_plan_length": float(np.mean([n for _, n in timed])),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--graph", required=True)
    parser.add_argument("--agent", required=True, help="an agent file after Experiment 4")
    parser.add_argument("--plans", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, help="write the measurements here")
    args = parser.parse_args()
    graph = load_graph(args.graph)
    knowledge = load_knowledge(args.agent)
    knowledge.require("naive_bayes", "planning", args.agent)
    result = measure(graph, knowledge, args.plans, args.seed)
    print(
        f"{args.graph}: {result['nodes']} nodes, {result['edges']} edges: "
        f"{1000 * result['seconds_per_plan']:.1f} ms a plan over {args.plans} plans "
        f"(the first {1000 * result['first_plan_seconds']:.0f} ms), peak "
        f"{result['peak_bytes'] / 2**20:.0f} MiB, mean plan {result['mean_plan_length']:.1f} edges"
    )
    if args.json:
        args.json.write_text(json.dumps({"graph": str(args.graph), **result}, indent=2) + "\n")


if __name__ == "__main__":
    main()
