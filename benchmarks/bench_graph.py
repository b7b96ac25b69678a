"""Graph-building speed, stage by stage (reach paper Experiment 1: 1001 nodes).

Prints items per second for sampling, collision checking of nodes and edges, node
rendering and swept regions, then builds the whole graph with ``build_graph`` and prints its
per-stage timings. Run by hand:

    python benchmarks/bench_graph.py [--nodes 1001] [--swept exact] [--workers 2] [--seed 0]
        [--sampling uniform|hand-in-view] [--frame-step 0.1]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from pps_drake.graph.build import SAMPLING, BuildSettings, build_graph
from pps_drake.graph.percepts import FRAME_STEP, PerceptRenderer, kinematic_swept
from pps_drake.graph.sampling import knn_edges, sample_nodes
from pps_drake.workcell.collision import FeasibilityChecker
from pps_drake.workcell.scenario import LoadScenario


def _timed(function, *args):
    start = time.perf_counter()
    result = function(*args)
    return result, time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="reach")
    parser.add_argument("--nodes", type=int, default=1001)
    parser.add_argument("--swept", choices=["exact", "hull"], default="exact")
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--sampling", choices=SAMPLING, default="uniform")
    parser.add_argument("--frame-step", type=float, default=FRAME_STEP, help="rad")
    args = parser.parse_args()
    scenario = LoadScenario(args.scenario)

    rows = []
    checker = FeasibilityChecker(scenario)
    rng = np.random.default_rng(args.seed)
    samples = rng.uniform(checker.lower, checker.upper, size=(20000, 7))
    free, seconds = _timed(checker.configs_free, samples)
    rows.append(("collision check, configurations", len(samples) / seconds, "configs/s"))
    q, seconds = _timed(sample_nodes, checker, args.nodes, np.random.default_rng(args.seed))
    rows.append(("sample collision-free nodes", len(q) / seconds, "nodes/s"))
    edges, seconds = _timed(knn_edges, q, 5)
    rows.append(("k-nearest-neighbour edges", len(edges) / seconds, "edges/s"))
    pairs = np.unique(np.sort(edges, axis=1), axis=0)
    _, seconds = _timed(checker.edges_free, q, pairs)
    rows.append(("collision check, edges (0.05 rad)", len(pairs) / seconds, "edges/s"))

    renderer = PerceptRenderer(scenario)
    renderer.observe(q[0], 0.0)
    views, seconds = _timed(lambda: [renderer.observe(qi, 1.0 + i) for i, qi in enumerate(q[:100])])
    rows.append(("node percepts, one process", 100 / seconds, "nodes/s"))
    masks = [{c: v.gripper for c, v in view.items()} for view in views]
    start = time.perf_counter()
    for e, (i, j) in enumerate(pairs[:60]):
        if i < 100 and j < 100:
            kinematic_swept(renderer, q[i], q[j], masks[i], masks[j], 1e5 + e, args.frame_step)
    done = sum(1 for i, j in pairs[:60] if i < 100 and j < 100)
    rate = done / (time.perf_counter() - start)
    rows.append((f"exact swept region ({args.frame_step} rad), one process", rate, "pairs/s"))
    seen = np.mean([any(v.gripper.any() for v in view.values()) for view in views])
    rows.append(("nodes with the gripper in some camera", 100 * seen, "%"))

    with tempfile.TemporaryDirectory() as folder:
        settings = BuildSettings(
            kind="sampled",
            nodes=args.nodes,
            swept=args.swept,
            seed=args.seed,
            sampling=args.sampling,
            frame_step=args.frame_step,
        )
        out = Path(folder) / "graph.h5"
        report, seconds = _timed(build_graph, scenario, settings, out, False, False, args.workers)
        size = out.stat().st_size / 1e6

    width = 40
    print(f"{'measurement':<{width}} {'value':>10}  unit")
    for label, value, unit in rows:
        print(f"{label:<{width}} {value:10.1f}  {unit}")
    print()
    print(
        f"build_graph: {report.nodes} nodes, {report.edges} directed edges "
        f"({report.dropped_edges} dropped), swept={args.swept}, sampling={args.sampling}, "
        f"workers={args.workers or 'all cores'}, "
        f"{seconds:.0f} s in all, file {size:.0f} MB"
    )
    for stage, stage_seconds in report.seconds.items():
        rate = report.items_per_second.get(stage, float("nan"))
        print(f"  {stage:<{width - 2}} {stage_seconds:8.1f} s {rate:10.1f} items/s")


if __name__ == "__main__":
    main()
