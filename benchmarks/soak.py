"""Soak: many babble edges in one process (the reach paper's Experiments 2-3 trials).

Run by hand, not in CI: ``python benchmarks/soak.py --edges 1000 [--graph G] [--json F]``.
Each edge is one babble trial as ``pps-drake experiment babble`` runs it (a fresh trial
diagram, the object stood up again where it was knocked). Every ``--every`` edges it
prints the resident memory, the wall time per edge and the edges whose simulation raised;
at the end it learns the cameras' thresholds from the soak's own IOUs (reach paper Fig. 5)
and checks every Bump the agent perceives (eq. 8) against the ground truth (the plant moved
the object). It states its memory bound and exits 1 when growth from the first report to
the last exceeds it. Without ``--graph`` it builds the reach scenario's Learning Graph.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import tempfile
import time
import traceback
from pathlib import Path

import numpy as np

from pps_drake.agent.knowledge import Knowledge
from pps_drake.experiments.babble import trial
from pps_drake.experiments.common import experiment_objects, setting_for
from pps_drake.graph.build import BuildSettings, build_graph
from pps_drake.graph.store import load_graph
from pps_drake.learning.events import camera_thresholds, edge_bump
from pps_drake.workcell.scenario import LoadScenario

MAX_GROWTH_MB = 100.0  # resident memory growth allowed from the first report to the last


def resident_mb() -> float:
    """This process's resident set size (MB), from /proc."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def bumps_against_truth(records: list[dict], cameras: list[str]) -> dict:
    """Thresholds learned from the records' IOUs, then perceived Bumps against the plant's."""
    values = {
        c: np.array([r["ious"][0][c] for r in records if r["ious"][0][c] is not None])
        for c in cameras
    }
    thresholds, _, _ = camera_thresholds(values)
    perceived = [edge_bump(r["ious"][0], r["ious_after"][0], thresholds) for r in records]
    perceived = np.array(perceived, bool)
    moved = np.array([r["moved"][0] for r in records], bool)
    return {
        "thresholds": thresholds,
        "perceived_bumps": int(perceived.sum()),
        "true_bumps": int(moved.sum()),
        "perceived_and_true": int((perceived & moved).sum()),
        "perceived_not_true": int((perceived & ~moved).sum()),
        "true_not_perceived": int((~perceived & moved).sum()),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--edges", type=int, default=1000, help="babble edges (default 1000)")
    parser.add_argument("--graph", help="a reach-scenario graph file (default: a Learning Graph)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the edges (default 0)")
    parser.add_argument("--every", type=int, default=100, help="edges between reports")
    parser.add_argument("--json", help="write the figures to this file")
    args = parser.parse_args()
    if args.edges < 1 or args.every < 1:
        parser.error(f"--edges {args.edges}, --every {args.every}: expected positive counts")
    logging.getLogger("drake").setLevel(logging.WARNING)
    with tempfile.TemporaryDirectory() as scratch:
        path = args.graph
        if path is None:
            path = Path(scratch) / "learning.h5"
            build_graph(LoadScenario("reach"), BuildSettings(kind="learning"), path, progress=False)
        graph = load_graph(path)
    setting = setting_for(graph, LoadScenario("reach"))
    knowledge = Knowledge(cameras=sorted(graph.cameras))
    objects = experiment_objects(setting)
    name = objects[int(np.random.default_rng(args.seed).integers(len(objects)))]
    records, failures, reports = [], [], []
    previous = None
    start = time.perf_counter()
    last = start
    print(f"soak: {args.edges} babble edges with the {name}, bound +{MAX_GROWTH_MB:.0f} MB")
    print(f"{'edges':>6} {'RSS MB':>8} {'s/edge':>7} {'failed':>6}")
    for t in range(args.edges):
        try:
            previous = trial(setting, graph, knowledge, args.seed, t, name, previous)
            records.append(previous)
        except Exception:  # a simulation that fails is what a soak is for: count, go on
            failures.append({"edge": t, "error": traceback.format_exc(limit=3)})
            previous = None
        if (t + 1) % args.every == 0 or t + 1 == args.edges:
            now = time.perf_counter()
            done = (t + 1) - (reports[-1]["edges"] if reports else 0)
            report = {
                "edges": t + 1,
                "rss_mb": round(resident_mb(), 1),
                "seconds_per_edge": round((now - last) / done, 2),
                "failed": len(failures),
            }
            last = now
            reports.append(report)
            print(
                f"{report['edges']:>6} {report['rss_mb']:>8.1f} "
                f"{report['seconds_per_edge']:>7.2f} {report['failed']:>6}",
                flush=True,
            )
    growth = reports[-1]["rss_mb"] - reports[0]["rss_mb"]
    bumps = bumps_against_truth(records, sorted(graph.cameras)) if records else {}
    summary = {
        "edges": args.edges,
        "seed": args.seed,
        "object": name,
        "graph": graph.digest(),
        "minutes": round((time.perf_counter() - start) / 60, 1),
        "reports": reports,
        "rss_growth_mb": round(growth, 1),
        "max_growth_mb": MAX_GROWTH_MB,
        "failures": failures,
        "bumps": bumps,
    }
    print(f"resident memory grew {growth:+.1f} MB after the first report (bound {MAX_GROWTH_MB})")
    print(f"simulations that raised: {len(failures)} of {args.edges}")
    if bumps:
        print(
            f"Bumps perceived {bumps['perceived_bumps']}, by ground truth {bumps['true_bumps']}: "
            f"{bumps['perceived_and_true']} both, {bumps['perceived_not_true']} perceived only, "
            f"{bumps['true_not_perceived']} missed"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(summary, indent=2) + "\n")
    return 1 if growth > MAX_GROWTH_MB or failures else 0


if __name__ == "__main__":
    sys.exit(main())
