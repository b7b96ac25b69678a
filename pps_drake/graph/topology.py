"""The nodes and edges of a sampled graph (reach paper §II.B-C, grasp paper §II.A): the
collision-free configurations drawn by the build's sampling and kept where the cameras see
the hand as it asks, and the edges between near nodes, before any percept is rendered.
``graph.build`` renders the percepts; ``tools/graph_starts.py`` uses this alone."""

from __future__ import annotations

import numpy as np

from pps_drake.graph import learning_graph, workers
from pps_drake.graph.checkpoint import BuildError, Checkpoint
from pps_drake.graph.sampling import (
    drop_colliding_edges,
    knn_edges,
    radius_edges,
    sample_around,
    sample_near_surface,
    sample_nodes,
)
from pps_drake.graph.settings import BuildSettings
from pps_drake.perception.masks import (
    background_depth,
    surface_gap,
)
from pps_drake.progress import bar as progress_bar
from pps_drake.workcell.collision import FeasibilityChecker
from pps_drake.workcell.scenario import DumpScenario, Scenario

# "hand-near-surface": the share of nodes drawn uniformly (kept where the hand is in view)
# before babbling goes on around the nodes where the hand is seen near a surface, the
# normal step (rad per joint) of those draws, and the surface gap (m) that counts as near.
NEAR_EXPLORE = 1 / 3
NEAR_SIGMA = 0.3
NEAR_SURFACE = 0.2
# What a sampled graph records of its sampling (GraphInfo.sampled); "near" for
# hand-near-surface only.
SAMPLED_COUNTS = ("drawn", "collision_free", "kept", "near")
HAND_IN_VIEW_PIXELS = 20
CANDIDATE_TIME_BASE = 1.0e8  # time stamps of candidate views, after every other item's
CANDIDATE_TIME = 0.5


def _bar(total: int, done: int, desc: str, progress: bool):
    return progress_bar(total, done, desc, progress, unit="item")


def _candidate_views(function, candidates, first, scenario_yaml, jobs, progress, desc):
    """``function``'s arrays for every candidate, each rendered at its own time stamp
    (``first`` numbers the candidates across batches)."""
    views: list[dict] = [{} for _ in candidates]

    def store(i, arrays):
        views[i] = arrays
        bar.update()

    tasks = [
        (i, q, CANDIDATE_TIME_BASE + CANDIDATE_TIME * (first + i)) for i, q in enumerate(candidates)
    ]
    with _bar(len(tasks), 0, desc, progress) as bar:
        workers.run(function, tasks, store, scenario_yaml, jobs)
    return views


def _hand_in_view(scenario_yaml: str, every: bool, jobs: int, progress: bool):
    """``keep`` for sample_nodes: whether the gripper is seen in some camera (in every
    camera, with ``every``) at each candidate (the agent's own segmentation of its cameras'
    images)."""
    seen_in = min if every else max

    def keep(candidates: np.ndarray, first: int) -> np.ndarray:
        views = _candidate_views(
            workers.gripper_task, candidates, first, scenario_yaml, jobs, progress, "hand in view?"
        )
        pixels = [seen_in(int(m.sum()) for m in masks.values()) for masks in views]
        return np.array(pixels, int) >= HAND_IN_VIEW_PIXELS

    return keep


def _hand_near_surface(scenario_yaml: str, depth_cameras: list[str], jobs: int, progress: bool):
    """``look`` for sample_near_surface: whether the gripper is seen in some camera, and
    whether some depth camera sees it within NEAR_SURFACE of the surface beneath it. The
    surfaces' depth is the farthest each pixel returned over the first candidates looked at."""
    background: dict[str, np.ndarray] = {}

    def look(candidates: np.ndarray, first: int) -> tuple[np.ndarray, np.ndarray]:
        views = _candidate_views(
            workers.surface_task,
            candidates,
            first,
            scenario_yaml,
            jobs,
            progress,
            "hand near a surface?",
        )
        for camera in depth_cameras:
            if camera not in background:
                background[camera] = background_depth(
                    np.array([v[f"{camera}/depth"] for v in views])
                )
        pixels = [max(int(m.sum()) for k, m in v.items() if "/" not in k) for v in views]
        seen = np.array(pixels, int) >= HAND_IN_VIEW_PIXELS
        near = [
            any(
                surface_gap(v[c], v[f"{c}/depth"], background[c]) < NEAR_SURFACE
                for c in depth_cameras
            )
            for v in views
        ]
        return seen, np.array(near, bool) & seen

    return look


def nodes_and_edges(
    scenario: Scenario, settings: BuildSettings, checkpoint: Checkpoint, jobs: int, progress: bool
):
    done = checkpoint.done("graph")
    if done:
        stored = checkpoint.get("graph", 0)
        return stored["q"], stored["edges"], int(stored["dropped"]), stored.get("sampled")
    q, edges, dropped, sampled = sample_topology(scenario, settings, jobs, progress)
    checkpoint.put("graph", 0, q=q, edges=edges, dropped=np.array(dropped), sampled=sampled)
    return q, edges, dropped, sampled


def sample_topology(
    scenario: Scenario, settings: BuildSettings, jobs: int = 1, progress: bool = False
) -> tuple[np.ndarray, np.ndarray, int, np.ndarray | None]:
    """A graph's nodes and edges before any percept is rendered (the build's first stage):
    q (N, 7), edges (E, 2), the edges dropped in collision, and the sampling's counts."""
    dropped = 0
    sampled = None
    if settings.kind == "learning":
        q, edges = learning_graph.load()
    else:
        checker = FeasibilityChecker(scenario)
        stats: dict = {}
        rng = np.random.default_rng(settings.seed)
        if settings.sampling in ("hand-near-surface", "natural-near-surface"):
            depth_cameras = [name for name, c in scenario.cameras.items() if c.depth]
            if not depth_cameras:
                raise BuildError(
                    f"sampling {settings.sampling!r} needs a depth camera; the scenario's "
                    f"cameras {sorted(scenario.cameras)} have none"
                )
            look = _hand_near_surface(DumpScenario(scenario), depth_cameras, jobs, progress)
            try:
                if settings.sampling == "natural-near-surface":
                    postures, _ = learning_graph.load()
                    q = sample_around(
                        checker, settings.nodes, rng, postures, settings.sigma, look, stats
                    )
                else:
                    q = sample_near_surface(
                        checker, settings.nodes, rng, look, NEAR_EXPLORE, NEAR_SIGMA, stats
                    )
            except ValueError as e:
                raise BuildError(f"sampling {settings.sampling!r}: {e}") from None
        else:
            keep = None
            if settings.sampling != "uniform":
                every = settings.sampling == "hand-in-every-view"
                keep = _hand_in_view(DumpScenario(scenario), every, jobs, progress)
            q = sample_nodes(checker, settings.nodes, rng, keep, stats)
        edges = radius_edges(q, settings.radius) if settings.radius else knn_edges(q, settings.k)
        edges, dropped = drop_colliding_edges(checker, q, edges)
        sampled = np.array([stats[key] for key in SAMPLED_COUNTS if key in stats])
    return q, edges, dropped, sampled
