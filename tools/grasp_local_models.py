"""How local the grasp graph's local Jacobians are (grasp paper §V.C), from the graph alone.

The ratio ``graph-info`` reports as ``jacobian_error_ratio`` (``planning.jacobian``), for the
hand centres c_i or, with ``--tips``, the fingertip halves' centres that the servo brings to
the target, over ``--nodes`` random nodes of N_J or all of them. A ratio near 1 means eq. 4's
one open-loop step is little better than staying put.

    python tools/grasp_local_models.py --graph grasp.h5 [--tips] [--nodes 300]
"""

from __future__ import annotations

import argparse
import logging

import numpy as np

from pps_drake.agent.grasp_planner import GraspPlanner
from pps_drake.graph.store import load_graph
from pps_drake.planning.jacobian import jacobian_error_ratio


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--graph", required=True, help="a grasp graph file")
    parser.add_argument("--camera", default="camera0")
    parser.add_argument("--nodes", type=int, help="nodes of N_J sampled (default: all)")
    parser.add_argument("--tips", action="store_true", help="the tip centres c + v/2 instead of c")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    logging.getLogger("drake").setLevel(logging.WARNING)
    graph = load_graph(args.graph, verify=False)
    planner = GraspPlanner.of(graph, args.camera)
    centres, n_j = (planner.tips, planner.n_j_tips) if args.tips else (planner.centres, planner.n_j)
    nodes = n_j
    if args.nodes is not None and args.nodes < len(n_j):
        nodes = np.random.default_rng(args.seed).choice(n_j, args.nodes, replace=False)
    ratio = jacobian_error_ratio(graph.q, centres, nodes, planner.neighbours)
    if np.isnan(ratio):
        raise SystemExit(f"{args.graph}: no node of N_J has 8 neighbours with a seen hand")
    print(f"{len(nodes)} nodes of N_J ({len(n_j)}), {'tip centres' if args.tips else 'centres'}")
    print(f"  nearest node            median {np.median(graph.nearest_distances()):.2f} rad")
    print(f"  edge                    median {np.median(graph.edge_lengths()):.2f} rad")
    print(f"  Ĵ's error over motion   median {ratio:.2f}")


if __name__ == "__main__":
    main()
