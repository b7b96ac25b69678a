"""How a PPS Graph serves the grasp paper's eq. 4 (§II, §V.C): how long its edges are, how
near its nodes, how many nodes have a local Jacobian (N_J) and how well Ĵ predicts a move
it was not fitted on. ``pps-drake graph-info`` prints them; ``reproduce`` records them."""

from __future__ import annotations

import numpy as np

from pps_drake.graph.pps_graph import PpsGraph
from pps_drake.planning.grasp import (
    depth_scale,
    scaled,
)
from pps_drake.planning.jacobian import MIN_NEIGHBOURS, jacobian_error_ratio, jacobian_nodes


def median(values: np.ndarray) -> float | None:
    """The median of the finite values; None when there is none."""
    values = np.asarray(values, float)
    values = values[np.isfinite(values)]
    return float(np.median(values)) if len(values) else None


def graph_statistics(graph: PpsGraph) -> dict:
    """``median_edge_rad`` and ``median_nearest_rad`` (joint space); for a graph with depth
    percepts also ``valid_depth_nodes``, ``n_j`` (§V.C: at least MIN_NEIGHBOURS neighbours
    with valid depth) and ``jacobian_error_ratio`` (``planning.jacobian``; None where
    undefined)."""
    out: dict = {
        "median_edge_rad": median(graph.edge_lengths()),
        "median_nearest_rad": median(graph.nearest_distances()),
    }
    depth = [c for c, p in sorted(graph.cameras.items()) if p.hand_centre is not None]
    if not depth:
        return out
    centres = graph.cameras[depth[0]].hand_centre
    n_j = jacobian_nodes(graph.q, centres, graph.neighbours, graph.num_nodes)
    try:
        commensurable = scaled(centres, depth_scale(centres))
    except ValueError:  # no depth spread: Ĵ is undefined
        commensurable = np.full_like(centres, np.nan)
    ratio = jacobian_error_ratio(graph.q, commensurable, n_j, graph.neighbours)
    return out | {
        "valid_depth_nodes": int(np.isfinite(centres).all(axis=1).sum()),
        "n_j": len(n_j),
        "n_j_rule": f"at least {MIN_NEIGHBOURS} neighbours and valid depth (grasp §V.C)",
        "jacobian_error_ratio": None if np.isnan(ratio) else ratio,
    }
