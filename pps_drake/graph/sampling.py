"""Sampling the PPS Graph's nodes and edges (reach paper §II.A, Experiment 1).

The physical robot tested random joint vectors for feasibility with MoveIt; here the
workcell's collision checker does it (``workcell.collision.FeasibilityChecker``: Drake's
``SceneGraphCollisionChecker``), on a model of the robot, table and room with no foreground
objects. The checker is used only while the graph is built; the agent never sees it.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.spatial import cKDTree

from pps_drake.workcell.collision import FeasibilityChecker
from pps_drake.workcell.scenario import ARM_DOF

MAX_DRAWS_PER_NODE = 500  # sample_near_surface gives up past this many draws per node


def sample_nodes(
    checker: FeasibilityChecker,
    count: int,
    rng: np.random.Generator,
    keep: Callable[[np.ndarray, int], np.ndarray] | None = None,
    stats: dict | None = None,
) -> np.ndarray:
    """``count`` random joint vectors, uniform within the joint limits, kept when collision
    free (Experiment 1) and, if given, when ``keep(candidates, first_index)`` says so (one
    bool per candidate; ``first_index`` numbers the candidates across batches). Draws in
    batches; the result depends only on the generator and ``keep``. ``stats``, if given,
    receives the numbers drawn, collision free and kept (by the last batch's end)."""
    kept: list[np.ndarray] = []
    drawn = collision_free = 0
    while len(kept) < count:
        batch = rng.uniform(checker.lower, checker.upper, size=(max(64, 2 * count), ARM_DOF))
        free = batch[checker.configs_free(batch)]
        collision_free += len(free)
        if keep is not None and len(free):
            free = free[keep(free, drawn)]
        drawn += len(batch)
        kept.extend(free)
    if stats is not None:
        stats.update(drawn=drawn, collision_free=collision_free, kept=len(kept))
    return np.array(kept[:count])


def _babble_around(
    checker: FeasibilityChecker,
    rng: np.random.Generator,
    centres: np.ndarray,
    sigma: float,
    size: int,
) -> np.ndarray:
    """``size`` draws, each one of ``centres`` picked at random with every joint moved by a
    normal step of ``sigma`` rad, clipped to the joint limits."""
    seeds = centres[rng.integers(len(centres), size=size)]
    return np.clip(seeds + rng.normal(0.0, sigma, size=seeds.shape), checker.lower, checker.upper)


def sample_near_surface(
    checker: FeasibilityChecker,
    count: int,
    rng: np.random.Generator,
    look: Callable[[np.ndarray, int], tuple[np.ndarray, np.ndarray]],
    explore: float,
    sigma: float,
    stats: dict | None = None,
) -> np.ndarray:
    """``count`` collision-free joint vectors where the agent sees its hand, most of them
    where it sees its hand near a surface. ``look(candidates, first_index)`` gives, per
    candidate, whether the hand is in view and whether it is near a surface. The first
    ``explore`` share of the nodes are uniform draws kept where the hand is in view (as
    ``sample_nodes``); the rest are drawn around nodes already kept near a surface (each
    joint moved by a normal step of ``sigma`` rad, clipped to its limits) and kept where the
    hand is near a surface too: babbling goes on where the hand met the world. Deterministic
    in the generator and ``look``. ``stats`` receives the numbers drawn, collision free,
    kept, and kept near a surface."""
    first = max(1, int(round(explore * count)))
    kept: list[np.ndarray] = []
    near: list[np.ndarray] = []
    drawn = collision_free = 0
    while len(kept) < count:
        if drawn > MAX_DRAWS_PER_NODE * count:
            raise ValueError(
                f"{drawn} draws kept {len(kept)} of {count} nodes ({len(near)} near a surface); "
                "the camera rarely sees the hand near a surface in this workcell"
            )
        exploring = len(kept) < first
        wanted = (first if exploring else count) - len(kept)
        if exploring or not near:  # uniform draws until some node is seen near a surface
            batch = rng.uniform(checker.lower, checker.upper, size=(max(64, 2 * wanted), ARM_DOF))
        else:
            batch = _babble_around(checker, rng, np.array(near), sigma, max(64, 2 * wanted))
        free = batch[checker.configs_free(batch)]
        if len(free):
            seen, close = look(free, drawn)
            take = np.flatnonzero(seen if exploring else seen & close)[:wanted]
            kept.extend(free[take])
            near.extend(free[take[close[take]]])
        collision_free += len(free)
        drawn += len(batch)
    if stats is not None:
        stats.update(drawn=drawn, collision_free=collision_free, kept=count, near=len(near))
    return np.array(kept)


def sample_around(
    checker: FeasibilityChecker,
    count: int,
    rng: np.random.Generator,
    postures: np.ndarray,
    sigma: float,
    look: Callable[[np.ndarray, int], tuple[np.ndarray, np.ndarray]],
    stats: dict | None = None,
) -> np.ndarray:
    """``count`` collision-free joint vectors babbled around ``postures`` (each draw one of
    them, every joint moved by a normal step of ``sigma`` rad, clipped to its limits), kept
    where ``look(candidates, first_index)`` says the hand is in view and near a surface.
    The grasp paper's graph was babbled where the arm naturally moves and is densest at the
    centre of its workspace (Fig. 5); around the postures of the arm's recorded motions (the
    Learning Graph's) the graph is dense enough for its edges to be short moves and its
    neighbourhoods local (§II.A, §V.C). Deterministic in the generator and ``look``."""
    postures = np.asarray(postures, dtype=np.float64).reshape(-1, ARM_DOF)
    kept: list[np.ndarray] = []
    drawn = collision_free = 0
    while len(kept) < count:
        if drawn > MAX_DRAWS_PER_NODE * count:
            raise ValueError(
                f"{drawn} draws kept {len(kept)} of {count} nodes; the camera rarely sees "
                f"the hand near a surface within {sigma} rad of the {len(postures)} postures"
            )
        wanted = count - len(kept)
        batch = _babble_around(checker, rng, postures, sigma, max(64, 2 * wanted))
        free = batch[checker.configs_free(batch)]
        if len(free):
            seen, close = look(free, drawn)
            kept.extend(free[np.flatnonzero(seen & close)[:wanted]])
        collision_free += len(free)
        drawn += len(batch)
    if stats is not None:
        stats.update(drawn=drawn, collision_free=collision_free, kept=count, near=count)
    return np.array(kept)


def knn_edges(q: np.ndarray, k: int) -> np.ndarray:
    """Each node joined to its k nearest neighbours in joint space, made symmetric (§II.A):
    directed edges (i, j), sorted."""
    _, neighbours = cKDTree(q).query(q, k=k + 1)
    pairs = {(int(i), int(j)) for i, row in enumerate(neighbours) for j in row[1:]}
    pairs |= {(j, i) for i, j in pairs}
    return np.array(sorted(pairs), dtype=np.int64).reshape(-1, 2)


def radius_edges(q: np.ndarray, radius: float) -> np.ndarray:
    """Edges between nodes closer than ``radius`` (rad) in joint space (grasp paper §II.A)."""
    pairs = cKDTree(q).query_pairs(radius, output_type="ndarray")
    both = np.concatenate([pairs, pairs[:, ::-1]]) if len(pairs) else np.zeros((0, 2), int)
    return np.unique(both.astype(np.int64), axis=0).reshape(-1, 2)


def drop_colliding_edges(
    checker: FeasibilityChecker, q: np.ndarray, edges: np.ndarray
) -> tuple[np.ndarray, int]:
    """Keeps the edges whose interpolation is collision free; a pair is kept or dropped in
    both directions together. Returns (edges, number of directed edges dropped)."""
    if len(edges) == 0:
        return edges, 0
    undirected = np.unique(np.sort(edges, axis=1), axis=0)
    free = checker.edges_free(q, undirected)
    allowed = {tuple(e) for e in undirected[free]}
    keep = np.array([tuple(sorted(e)) in allowed for e in edges.tolist()], bool)
    return edges[keep], int((~keep).sum())
