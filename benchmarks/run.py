"""The project's speed in one table: a graph build, reach-avoid plans from 1k to 30k nodes
(and their peak memory), simulated seconds per wall second in a reach-avoid trial, and
Experiment 6's trials per minute, with the machine they ran on.

    python benchmarks/run.py [--quick] --json FILE [--work DIR] [--agent A.json]

- Build: the reach scenario's sampled graph of 1001 nodes, seed 1, one worker per core:
  hand-in-view with exact swept regions (``build_seconds_1001``); with ``--quick`` uniform
  sampling with hull regions instead, reported as ``build`` only; ``--graph`` skips it.
- Plans (``plan_seconds``, ``plan_peak_bytes``): ``planning.reach_avoid.plan_reach`` at the
  home node with stand-in objects (discs where the gripper is seen at random nodes,
  ``bench_planning.disc_views``). 1001 nodes is the graph just built; larger graphs are
  synthetic, k copies of its edges and swept regions with every other edge's head moved to
  the next copy, so the copies make one graph. Peak memory is what one plan allocates
  (tracemalloc, on a plan apart from the timed ones), beside the graph and its index.
- Trials (``sim_realtime``, ``exp6_trials_per_minute``): Experiment 6 on the graph just
  built (seed 9), one process for the simulated-time rate, one worker per core for the
  trial rate. The agent is ``--agent`` (default: the agent of results/, seed 1201, as
  Experiment 4 left it), whose cameras match the reach scenario's.

The full run takes about half an hour on 2 cores (mostly the exact build); ``--quick``
about 10 minutes.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import time
from pathlib import Path

import numpy as np
from bench_planning import measure

from pps_drake.agent.knowledge import load_knowledge
from pps_drake.experiments import reach_avoid
from pps_drake.graph.build import BuildSettings, build_graph
from pps_drake.graph.store import load_graph
from pps_drake.learning.edge_index import EdgeIndex
from pps_drake.workcell.scenario import LoadScenario

AGENT = Path(__file__).parent.parent / "results/reach/seed1201/agent_exp6.json"
SIZES = (1, 3, 10, 30)  # copies of the 1001-node graph


def _machine() -> dict:
    memory = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    return {
        "cpus": os.cpu_count(),
        "memory_gib": round(memory / 2**30, 1),
        "processor": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        "system": f"{platform.system()} {platform.release()}",
    }


def build(work: Path, quick: bool) -> tuple[Path, dict]:
    settings = BuildSettings(
        kind="sampled",
        nodes=1001,
        seed=1,
        swept="hull" if quick else "exact",
        sampling="uniform" if quick else "hand-in-view",
    )
    path = work / f"graph_{settings.sampling}_{settings.swept}.h5"
    start = time.perf_counter()
    build_graph(LoadScenario("reach"), settings, path, progress=False)
    seconds = time.perf_counter() - start
    return path, {
        "nodes": settings.nodes,
        "sampling": settings.sampling,
        "swept": settings.swept,
        "seconds": seconds,
        "workers": os.cpu_count(),
    }


def synthetic(index: EdgeIndex, edges: np.ndarray, nodes: int, copies: int):
    """``copies`` copies of a graph's edges and packed swept regions; in every copy but the
    last, every other edge's head moves to the next copy."""
    if copies == 1:
        return index, edges, nodes
    rows = []
    for m in range(copies):
        block = edges + m * nodes
        if m + 1 < copies:
            block[::2, 1] += nodes
        rows.append(block)
    packed = {c: np.concatenate([p] * copies) for c, p in index.packed.items()}
    moments = None
    if index.moments is not None:
        moments = {c: np.concatenate([p] * copies) for c, p in index.moments.items()}
    return EdgeIndex(packed, index.width, moments), np.concatenate(rows), nodes * copies


def plans(graph, knowledge, copies: int, count: int, seed: int = 0) -> dict:
    """``bench_planning.measure`` in ``copies`` copies of the graph (``synthetic``)."""
    index, edges, nodes = synthetic(EdgeIndex.of(graph), graph.edges, graph.num_nodes, copies)
    result = measure(graph, knowledge, count, seed, index, edges, nodes)
    return {
        "nodes": nodes,
        "edges": len(edges),
        "seconds": result["seconds_per_plan"],
        "peak": result["peak_bytes"],
    }


def trials(graph, graph_path: Path, knowledge, work: Path, environments: int) -> dict:
    """Simulated seconds per wall second in one process, and trials per minute with one
    worker per core (Experiment 6, seed 9). Each run starts afresh: an experiment resumes
    the log it finds in its folder, and a resumed run would time nothing."""
    scenario = LoadScenario("reach")
    out = work / "exp6_one"
    shutil.rmtree(out, ignore_errors=True)
    start = time.perf_counter()
    reach_avoid.run(graph, knowledge, 1, 9, out, scenario, "reach", progress=False)
    wall = time.perf_counter() - start
    records = [json.loads(x) for x in (out / "trials.jsonl").read_text().splitlines()[1:]]
    simulated = sum(max(e["t_end"] for e in r["edges"]) for r in records if r["edges"])
    out = work / "exp6_parallel"
    shutil.rmtree(out, ignore_errors=True)
    start = time.perf_counter()
    reach_avoid.run(
        graph,
        knowledge,
        environments,
        9,
        out,
        scenario,
        "reach",
        progress=False,
        graph_path=graph_path,
        workers=os.cpu_count() or 1,
    )
    minutes = (time.perf_counter() - start) / 60
    return {
        "sim_realtime": simulated / wall,
        "exp6_trials_per_minute": 2 * environments / minutes,
        "exp6_trials": 2 * environments,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a faster build, fewer trials")
    parser.add_argument("--json", type=Path, required=True, help="write the measurements here")
    parser.add_argument("--work", type=Path, default=Path("benchmark-work"), help="scratch folder")
    parser.add_argument("--agent", type=Path, default=AGENT, help="an agent after Experiment 4")
    parser.add_argument("--plans", type=int, default=10, help="plans timed at each size")
    parser.add_argument(
        "--graph", type=Path, help="time plans and trials on this 1001-node graph, no build"
    )
    args = parser.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    knowledge = load_knowledge(args.agent)
    knowledge.require("naive_bayes", "the benchmark's plans", args.agent)

    if args.graph:
        graph_path, built = args.graph, None
    else:
        graph_path, built = build(args.work, args.quick)
    graph = load_graph(graph_path)
    growth = [plans(graph, knowledge, k, args.plans) for k in SIZES]
    rates = trials(graph, graph_path, knowledge, args.work, 2 if args.quick else 10)
    exact = built is not None and built["sampling"] == "hand-in-view" and built["swept"] == "exact"
    result = {
        "quick": args.quick,
        "machine": _machine(),
        "build": built,
        "build_seconds_1001": built["seconds"] if exact else None,
        "plan_seconds": {str(g["nodes"]): g["seconds"] for g in growth},
        "plan_peak_bytes": {str(g["nodes"]): g["peak"] for g in growth},
        "plan_edges": {str(g["nodes"]): g["edges"] for g in growth},
        **rates,
    }
    args.json.write_text(json.dumps(result, indent=2) + "\n")
    print(f"machine: {result['machine']}")
    if built is not None:
        print(
            f"build  {built['nodes']} nodes, {built['sampling']}, {built['swept']} swept "
            f"regions: {built['seconds'] / 60:.1f} min on {built['workers']} workers"
        )
    print(f"{'nodes':>7} {'edges':>8} {'ms per plan':>12} {'peak MiB':>9}")
    for g in growth:
        ms, mib = 1000 * g["seconds"], g["peak"] / 2**20
        print(f"{g['nodes']:>7} {g['edges']:>8} {ms:>12.1f} {mib:>9.0f}")
    print(f"reach-avoid trial: {rates['sim_realtime']:.2f} simulated s per wall s")
    print(
        f"Experiment 6: {rates['exp6_trials_per_minute']:.1f} trials/min over "
        f"{rates['exp6_trials']} trials on {os.cpu_count()} workers"
    )


if __name__ == "__main__":
    main()
