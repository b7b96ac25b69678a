"""Planning reaches on the PPS Graph (reach paper §II.F–I, eqs. 12–15, Fig. 7).

Plain Python over networkx: a graph's topology, per-edge feature sets or probabilities in,
a trajectory (a list of edge rows) out.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence

import networkx as nx
import numpy as np

from pps_drake.learning.bump_table import BumpTable, key


def candidate_final_edges(features: Sequence[frozenset], table: BumpTable) -> list[int]:
    """E*: the edges whose feature set B has the highest P(Bump | B); while that set is
    empty, edges with B of progressively lower P(Bump | B) are included (§II.F). Feature
    sets never seen yet count as P = 0, after every seen one."""
    keys = {b: key(b) for b in set(features)}  # few distinct sets among many edges
    by_key: dict[str, list[int]] = {}
    for e, b in enumerate(features):
        by_key.setdefault(keys[b], []).append(e)
    order = [k for k, _ in table.ranked() if k in by_key]
    order += sorted(k for k in by_key if k not in table.moves)
    return sorted(by_key[order[0]]) if order else []


def shortest_reach(
    graph: nx.DiGraph, start: int, final_edges: Sequence[int], edges: np.ndarray
) -> list[int]:
    """The lowest-cost trajectory from ``start`` whose last edge is in ``final_edges``, each
    edge costing 1 (Dijkstra, §II.F). Returns edge rows; ties go to the lower edge row."""
    if not final_edges:
        return []
    lengths, paths = nx.single_source_dijkstra(graph, start)
    best = None
    for e in sorted(final_edges):
        i = int(edges[e, 0])
        if i in lengths and (best is None or lengths[i] < lengths[best[1]]):
            best = (e, i)
    if best is None:
        return []
    e, i = best
    nodes = paths[i]
    return [graph.edges[a, b]["e"] for a, b in zip(nodes[:-1], nodes[1:], strict=True)] + [e]


def p_full(trajectory: Sequence[int], p_target: Callable[[int], float]) -> float:
    """P(Full | T) = P(Bump | D_{e_L,1}) Π_{l<L} (1 − P(Bump | D_{e_l,1})) (eq. 12)."""
    *before, last = trajectory
    return p_target(last) * math.prod(1.0 - p_target(e) for e in before)


def p_avoid(trajectory: Sequence[int], p_obstacles: Sequence[Callable[[int], float]]) -> float:
    """P(Avoid | T) = Π_{k≥2} Π_l (1 − P(Bump | D_{e_l,k})) (eq. 13)."""
    return math.prod(1.0 - p(e) for p in p_obstacles for e in trajectory)


def p_both(trajectory, p_target, p_obstacles) -> float:
    """P(Both Goals | T) = P(Full | T) · P(Avoid | T) (eq. 14)."""
    return p_full(trajectory, p_target) * p_avoid(trajectory, p_obstacles)


def best_trajectory(
    graph: nx.DiGraph,
    start: int,
    final_edges: Sequence[int],
    edges: np.ndarray,
    p_target: Mapping[int, float] | np.ndarray,
    p_obstacles: Sequence[Mapping[int, float] | np.ndarray] = (),
    preference: Mapping[int, float] | None = None,
    tolerance: float = 0.9,
) -> tuple[list[int], float]:
    """T* = argmax_T P(Both Goals | T) over all trajectories from ``start`` ending with an
    edge of E* (eq. 15), and its probability.

    Since eq. 14 is a product over edges, −log P(Both | T) is a sum of edge weights: each
    edge before the last costs −log(1 − p_target) − Σ_k log(1 − p_k), and the last one
    −log p_target − Σ_k log(1 − p_k). Dijkstra over these weights finds the exact maximum.

    With ``preference`` (a score per final edge), near-ties are broken by it: of the best
    trajectories to each final edge, those within a factor ``tolerance`` of the maximum
    P(Both | T), the one whose final edge scores highest is taken.
    """
    tiny = 1e-300
    p_target = np.asarray(
        p_target if not isinstance(p_target, Mapping) else [p_target[e] for e in range(len(edges))],
        dtype=float,
    )
    avoid = np.zeros(len(edges))
    for p in p_obstacles:
        p = p if not isinstance(p, Mapping) else [p[e] for e in range(len(edges))]
        avoid -= np.log(np.maximum(1.0 - np.asarray(p, dtype=float), tiny))
    before = -np.log(np.maximum(1.0 - p_target, tiny)) + avoid  # an edge before the last
    log_p = np.log(np.maximum(p_target, tiny))  # the last edge costs −log p + avoid
    heads, tails = edges[:, 0].tolist(), edges[:, 1].tolist()
    nx.set_edge_attributes(
        graph, dict(zip(zip(heads, tails, strict=True), before.tolist(), strict=True)), "cost"
    )
    lengths, paths = nx.single_source_dijkstra(graph, start, weight="cost")
    scored = [
        (lengths[heads[e]] - float(log_p[e]) + float(avoid[e]), e)
        for e in sorted(final_edges)
        if heads[e] in lengths
    ]
    if not scored:
        return [], 0.0
    cost, e = min(scored)
    if preference is not None:
        near = [(c, f) for c, f in scored if c <= cost - math.log(tolerance)]
        cost, e = max(near, key=lambda s: (preference[s[1]], -s[0], -s[1]))
    nodes = paths[int(edges[e, 0])]
    trajectory = [graph.edges[a, b]["e"] for a, b in zip(nodes[:-1], nodes[1:], strict=True)] + [e]
    return trajectory, math.exp(-cost)
