"""Time of one reach-avoid plan in a PPS Graph (reach paper §II.F–I, eqs. 9–15).

The agent's ``_plan`` step as a trial runs it at n_1: the feature set B of every edge for
the target (eq. 9 and its synchronous refinements), E*, the synchronous cover of E*, the D
features and P(Bump | D) of every edge for the target and the obstacle (eqs. 10–11), and T*
(eq. 15). The two objects are stand-ins drawn from the graph itself: in each camera a disc
where the gripper is seen at a randomly chosen node (the target) and at another one (the
obstacle), so that some edges meet them as real objects on the table would. The agent file
must hold a Naive Bayes model (the agent after Experiment 4).

Run by hand: ``python benchmarks/bench_planning.py --graph G.h5 --agent A.json [--plans N]
[--json FILE]``. Prints seconds per plan (the first plan on a graph, which also indexes its
swept regions, timed apart) and the peak memory a plan allocates (tracemalloc, beyond
the loaded graph); ``--json`` writes them as ``seconds_per_plan``, ``first_plan_seconds``
and ``peak_bytes``.
"""

from __future__ import annotations

import argparse
import json
import time
import tracemalloc
from pathlib import Path

import numpy as np

from pps_drake.agent.knowledge import load_knowledge
from pps_drake.experimenter import stand_in_views
from pps_drake.experiments.common import setting_for
from pps_drake.graph.pps_graph import PpsGraph
from pps_drake.graph.store import load_graph
from pps_drake.systems.pps_agent import Memory, PpsAgent, Task

RADIUS = 4  # px: about the green cube's size in these cameras


def disc_views(graph: PpsGraph, node: int) -> dict[str, np.ndarray]:
    """A disc of RADIUS px where the gripper is seen at ``node`` (``stand_in_views``)."""
    return stand_in_views(graph, node, RADIUS)


def measure(graph: PpsGraph, agent: PpsAgent, home: int, plans: int, seed: int) -> dict:
    """Times ``plans`` reach-avoid plans at ``home`` after a first one, with random stand-in
    objects (``disc_views``), and the peak memory one more plan allocates."""
    rng = np.random.default_rng(seed)
    seen = [
        n for n in range(graph.num_nodes) if all(p.gripper[n].any() for p in graph.cameras.values())
    ]

    def plan() -> tuple[float, int]:
        target, obstacle = rng.choice(seen, 2, replace=False)
        memory = Memory(node=home, rng=np.random.default_rng(0))
        memory.objects = [disc_views(graph, target), disc_views(graph, obstacle)]
        start = time.perf_counter()
        agent._plan(memory)
        return time.perf_counter() - start, len(memory.plan)

    first, _ = plan()
    timed = [plan() for _ in range(plans)]
    tracemalloc.start()  # apart from the timed plans: tracing slows every allocation
    try:
        plan()
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    return {
        "nodes": graph.num_nodes,
        "edges": graph.num_edges,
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
    agent = PpsAgent(graph, knowledge, Task("reach-avoid", 2))
    result = measure(graph, agent, setting_for(graph).home, args.plans, args.seed)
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
