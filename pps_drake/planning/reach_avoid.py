"""The reach plan from what the agent knows and sees (reach paper §II.F–I, eqs. 9–15): B
of every edge for the target (with its synchronous refinements), E*, the synchronous cover
of E*, P(Bump | D) of every edge for the target and each obstacle, then T* (or, without a
Naive Bayes model or obstacles to avoid, the shortest reach).

The whole-graph features come from ``learning.edge_index``; the search is
``planning.reach``'s. The agent's planning step (``PpsAgent``) is this function.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import networkx as nx
import numpy as np

from pps_drake.learning.bump_table import BumpTable
from pps_drake.learning.edge_index import EdgeIndex
from pps_drake.learning.features import synchronous_cover
from pps_drake.planning.reach import best_trajectory, candidate_final_edges, shortest_reach

ObjectViews = Mapping[str, np.ndarray]


@dataclass
class ReachPlan:
    """A trajectory (edge rows) and what chose it."""

    trajectory: list[int]
    info: dict = field(default_factory=dict)


def final_covers(
    index: EdgeIndex, edges: Sequence[int], views: ObjectViews, features: Sequence[frozenset]
) -> dict[int, float] | None:
    """The synchronous cover of the object by each of ``edges`` over the cameras of its B
    (``learning.features.synchronous_cover``); None for a graph without moments."""
    if index.moments is None:
        return None
    return {
        e: synchronous_cover(
            {c: index.moments[c][e] for c in index.moments if c in features[e]}, views
        )
        for e in edges
    }


def p_bump_of_edges(
    index: EdgeIndex,
    views: ObjectViews,
    model,
    table: BumpTable,
    cameras: list[str],
    features: Sequence[frozenset] | None = None,
) -> np.ndarray:
    """P(Bump | D) of every edge for one object (eq. 11), D over ``cameras`` (the model's
    order), each edge's prior P(Bump) the P(Bump | B) table's for its feature set B (§II.G).
    ``features``: B of every edge over all the index's cameras, when the caller has it and
    those are the model's cameras."""
    if features is None or set(cameras) != set(index.packed):
        features = index.features(views, cameras)
    rows = index.d_matrix(views, cameras)
    priors = {b: table.prior(b) for b in set(features)}
    return model.p_bump(rows, np.array([priors[b] for b in features], dtype=float))


def plan_reach(
    index: EdgeIndex,
    topology: nx.DiGraph,
    edges: np.ndarray,
    start: int,
    objects: Sequence[ObjectViews],
    table: BumpTable,
    model=None,
    model_cameras: list[str] | None = None,
    avoid: bool = True,
) -> ReachPlan:
    """The trajectory from ``start`` for ``objects[0]`` the target and the rest obstacles:
    T* by eq. 15 when ``avoid`` and a Naive Bayes ``model`` are given (near-ties to the
    final edge of most synchronous cover), else the shortest reach ending in E*."""
    target, obstacles = objects[0], objects[1:]
    features = index.features(target)
    final = candidate_final_edges(features, table)
    cover = final_covers(index, final, target, features)
    info: dict = {}
    if avoid and model is not None:
        cameras = model_cameras or sorted(index.packed)
        p_target = p_bump_of_edges(index, target, model, table, cameras, features)
        p_obstacles = [p_bump_of_edges(index, v, model, table, cameras) for v in obstacles]
        trajectory, p = best_trajectory(topology, start, final, edges, p_target, p_obstacles, cover)
        info["p_both"] = p
    else:
        trajectory = shortest_reach(topology, start, final, edges)
    last = trajectory[-1] if trajectory else None
    info |= {
        "candidates": len(final),
        "final_features": sorted(features[last]) if last is not None else None,
        "final_cover": cover[last] if cover is not None and last is not None else None,
        "p_bump_given_b": table.p_bump_given_b(features[last]) if last is not None else None,
    }
    return ReachPlan(trajectory, info)
