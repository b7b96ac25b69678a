"""How local the grasp graph's local Jacobians are (grasp paper §V.C), from the graph alone.

For ``--nodes`` random nodes of N_J the agent's own data answers: how far (rad) its nearest
neighbour lies, and how well Ĵ, fitted over the node's other neighbours, predicts where
that nearest neighbour's hand is seen (c_j in scaled (u, v, d) pixels) against not moving
at all. A ratio near 1 means eq. 4's one open-loop step is little better than staying put;
``cosine-servo`` corrects the same model at every look instead.

    python tools/grasp_local_models.py --graph grasp.h5 [--tips] [--nodes 300]
"""

from __future__ import annotations

import argparse
import logging

import numpy as np

from pps_drake.agent.grasping import GraspPlanner
from pps_drake.graph.store import load_graph
from pps_drake.planning.grasp import MIN_NEIGHBOURS, local_jacobian


def held_out_errors(q, centres, nodes, neighbours) -> np.ndarray:
    """Rows (nearest-neighbour distance, prediction error, no-motion error) per node."""
    rows = []
    for n in nodes:
        js = np.array([j for j in neighbours(n) if np.all(np.isfinite(centres[j]))], int)
        if len(js) < MIN_NEIGHBOURS + 1:
            continue
        distance = np.linalg.norm(q[js] - q[n], axis=1)
        order = np.argsort(distance)
        held, rest = js[order[0]], js[order[1:]]
        try:
            J = local_jacobian(q[rest] - q[n], centres[rest] - centres[n])
        except ValueError:
            continue
        predicted = centres[n] + (q[held] - q[n]) @ J
        rows.append(
            (
                distance[order[0]],
                np.linalg.norm(predicted - centres[held]),
                np.linalg.norm(centres[held] - centres[n]),
            )
        )
    return np.array(rows).reshape(-1, 3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--graph", required=True, help="a grasp graph file")
    parser.add_argument("--camera", default="camera0")
    parser.add_argument("--nodes", type=int, default=300, help="nodes of N_J sampled (default 300)")
    parser.add_argument("--tips", action="store_true", help="the tip centres c + v/2 instead of c")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    logging.getLogger("drake").setLevel(logging.WARNING)
    graph = load_graph(args.graph, verify=False)
    planner = GraspPlanner.of(graph, args.camera)
    centres, n_j = (planner.tips, planner.n_j_tips) if args.tips else (planner.centres, planner.n_j)
    rng = np.random.default_rng(args.seed)
    nodes = rng.choice(n_j, min(args.nodes, len(n_j)), replace=False)
    rows = held_out_errors(graph.q, centres, nodes, planner.neighbours)
    if not len(rows):
        raise SystemExit(f"{args.graph}: no node of N_J has {MIN_NEIGHBOURS + 1} neighbours")
    near, error, still = rows.T
    print(f"{len(rows)} nodes of N_J ({len(n_j)}), {'tip centres' if args.tips else 'centres'}")
    print(f"  nearest neighbour       median {np.median(near):.2f} rad")
    print(f"  Ĵ's prediction error    median {np.median(error):.1f} px")
    print(f"  not moving at all       median {np.median(still):.1f} px")
    print(f"  ratio                   median {np.median(error / still):.2f}")


if __name__ == "__main__":
    main()
