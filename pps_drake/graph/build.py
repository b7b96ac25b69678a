"""Building a PPS Graph, resumably (reach paper §II.A–B; grasp paper §II.A).

Stages: nodes (sampled with the collision checker, or the Learning Graph's recorded poses),
edges (k nearest neighbours made symmetric, colliding ones dropped; or a distance
threshold; or the Learning Graph's recorded edges), node percepts, swept regions, and the
robot segments. Every finished node or edge is committed to a SQLite checkpoint beside the
output file, so a build stopped by Ctrl-C or kill loses at most the item in progress and
``resume=True`` finishes it. The graph file is written once, at the end.
"""

from __future__ import annotations

import functools
import os
import time
from dataclasses import asdict, dataclass, field
from importlib import metadata
from pathlib import Path

import numpy as np

from pps_drake.files import hold_lock
from pps_drake.graph import workers
from pps_drake.graph.checkpoint import BuildError, open_checkpoint
from pps_drake.graph.pps_graph import CameraPercepts, GraphInfo, PpsGraph
from pps_drake.graph.settings import SAMPLING, BuildSettings, for_scenario  # noqa: F401
from pps_drake.graph.store import save_graph
from pps_drake.graph.topology import (  # noqa: F401
    HAND_IN_VIEW_PIXELS,
    NEAR_SURFACE,
    SAMPLED_COUNTS,
    _bar,
    nodes_and_edges,
    sample_topology,
)
from pps_drake.perception.masks import (
    background_image,
    finger_vector,
    robot_segments,
    swept_hull,
    without_depth_edges,
    without_gripper,
)
from pps_drake.workcell.scenario import DumpScenario, Scenario

# Time stamps (s) at which items are rendered: they fix each item's image noise.
NODE_TIME = 1.0
SWEPT_FORMAT = "moments"  # what a checkpoint's swept items hold (CameraPercepts.moments)
EDGE_TIME_BASE = 1.0e5
EDGE_TIME = 10.0


@dataclass
class BuildReport:
    path: Path
    digest: str
    nodes: int
    edges: int
    dropped_edges: int
    seconds: dict[str, float] = field(default_factory=dict)
    items_per_second: dict[str, float] = field(default_factory=dict)


def _versions() -> dict[str, str]:
    names = ("pps_drake", "drake", "numpy", "opencv-python-headless", "h5py")
    versions = {}
    for name in names:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "unknown"
    return versions


def _one_build_per_file(build):
    """Holds ``OUT.lock`` (beside the graph file) while ``build`` runs: a second build of
    the same --out, or its --resume, is refused at once rather than breaking the first. An
    --out that is a symbolic link is built where it points (its checkpoint and lock beside
    the file itself, so that a build through the link and one of the file meet), and the
    link is kept."""

    @functools.wraps(build)
    def locked(scenario, settings, out, *args, **kwargs):
        given = Path(out)
        out = Path(os.path.realpath(given)) if given.is_symlink() else given

        def refusal(why: str) -> BuildError:
            return BuildError(f"--out {given}: {why}")

        wait = "wait for that build to end, or choose another --out"
        with hold_lock(out.with_name(out.name + ".lock"), refusal, wait):
            return build(scenario, settings, out, *args, **kwargs)

    return locked


@_one_build_per_file
def build_graph(
    scenario: Scenario,
    settings: BuildSettings,
    out: str | Path,
    resume: bool = False,
    progress: bool = True,
    jobs: int | None = None,
) -> BuildReport:
    """Builds the graph ``settings`` describe in ``scenario`` and writes it to ``out``,
    rendering in ``jobs`` worker processes (default: one per core)."""
    jobs = jobs or os.cpu_count() or 1
    settings.check()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    scenario_yaml = DumpScenario(scenario)
    identity = {
        "settings": asdict(settings),
        "scenario": scenario_yaml,
        "swept_format": SWEPT_FORMAT,
    }
    checkpoint = open_checkpoint(out, resume, identity)
    seconds: dict[str, float] = {}
    counts: dict[str, int] = {}

    start = time.perf_counter()
    try:
        q, edges, dropped, sampled = nodes_and_edges(scenario, settings, checkpoint, jobs, progress)
    except Exception:
        # Nothing finished yet: a checkpoint without items has nothing to resume.
        if not checkpoint.done("graph"):
            checkpoint.close()
            checkpoint.path.unlink(missing_ok=True)
        raise
    seconds["nodes and edges"] = time.perf_counter() - start
    counts["nodes and edges"] = len(q) + len(edges)

    start = time.perf_counter()
    done = checkpoint.done("node")
    with _bar(len(q), len(done), "node percepts", progress) as bar:

        def store_node(i, arrays):
            checkpoint.put("node", i, **arrays)
            bar.update()

        tasks = [(i, q[i], NODE_TIME * (i + 1)) for i in range(len(q)) if i not in done]
        workers.run(workers.node_task, tasks, store_node, scenario_yaml, jobs)
    nodes = [checkpoint.get("node", i) for i in range(len(q))]
    cameras = list(scenario.cameras)
    gripper = {c: np.stack([n[f"{c}/gripper"] for n in nodes]) for c in cameras}
    rgb = {c: np.stack([n[f"{c}/rgb"] for n in nodes]) for c in cameras}
    robot = {c: robot_segments(rgb[c]) | gripper[c] for c in cameras}
    background = {c: background_image(rgb[c]) for c in cameras}
    seconds["node percepts"] = time.perf_counter() - start
    counts["node percepts"] = len(q) - len(done)

    start = time.perf_counter()
    moments, arm_moments, rendered = _swept_regions(
        scenario_yaml,
        settings,
        q,
        edges,
        (gripper, robot, background),
        checkpoint,
        cameras,
        jobs,
        progress,
    )
    seconds["swept regions"] = time.perf_counter() - start
    counts["swept regions"] = rendered

    start = time.perf_counter()
    percepts = {}
    for c in cameras:
        depth = hand = finger = None
        if scenario.cameras[c].depth:
            depth = np.stack([n[f"{c}/depth"] for n in nodes]).astype(np.float32)
            hand = np.stack([n[f"{c}/hand_centre"] for n in nodes])
            finger = _finger_vectors(gripper[c], robot[c], depth)
        percepts[c] = CameraPercepts(
            rgb=rgb[c],
            gripper=gripper[c],
            robot=robot[c],
            swept=moments[c] != 0 if moments is not None else None,
            # A hull has no parts of the move to tell apart.
            moments=moments[c] if settings.swept == "exact" else None,
            arm_moments=arm_moments[c] if arm_moments else None,
            depth=depth,
            hand_centre=hand,
            finger=finger,
        )
    info = GraphInfo(
        kind=settings.kind,
        seed=settings.seed,
        scenario_yaml=scenario_yaml,
        settings=asdict(settings),
        versions=_versions(),
        dropped_edges=dropped,
        sampled=dict(zip(SAMPLED_COUNTS, map(int, sampled), strict=False))
        if sampled is not None
        else {},
    )
    graph = PpsGraph(q=q, edges=edges, cameras=percepts, info=info)
    digest = save_graph(graph, out)
    seconds["file"] = time.perf_counter() - start
    counts["file"] = len(q)
    checkpoint.close()
    checkpoint.path.unlink()
    rates = {k: counts[k] / seconds[k] for k in seconds if seconds[k] > 0 and counts[k]}
    return BuildReport(out, digest, len(q), len(edges), dropped, seconds, rates)


def _finger_vectors(gripper: np.ndarray, robot: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """v_i for every node (``finger_vector``, its depths read off silhouette edges), NaN
    rows where it is unknown."""
    depth = without_depth_edges(depth)
    rows = [finger_vector(g, r, d) for g, r, d in zip(gripper, robot, depth, strict=True)]
    return np.array([np.full(3, np.nan) if v is None else v for v in rows]).reshape(-1, 3)


def _with_ends(codes: np.ndarray, g_i: np.ndarray, g_j: np.ndarray) -> np.ndarray:
    """Marks the start mask in the first part and the end mask in the last one used."""
    last = max(int(codes.max()).bit_length() - 1, 0)
    return codes | g_i.astype(np.uint16) | (g_j.astype(np.uint16) << last)


def _swept_regions(scenario_yaml, settings, q, edges, nodes, checkpoint, cameras, jobs, progress):
    """Moment codes of the gripper (CameraPercepts.moments) for every edge, the stored node
    masks marked in the first and last part, and with ``settings.arm_moments`` those of the
    rest of the arm (CameraPercepts.arm_moments); ``nodes`` = (G, R, background) per
    camera. Returns (gripper codes, arm codes or None, items computed now)."""
    gripper, robot, background = nodes
    if settings.swept == "none":
        return None, None, 0
    if settings.swept == "hull":
        codes = {
            c: np.stack([swept_hull(gripper[c][i], gripper[c][j]) for i, j in edges]).astype(
                np.uint16
            )
            if len(edges)
            else np.zeros((0, *gripper[c].shape[1:]), np.uint16)
            for c in cameras
        }
        return codes, None, len(edges)
    video = settings.kind == "learning"
    if video:
        # Videos of the simulated motion, one per directed edge (§II.B).
        items = {e: (int(i), int(j)) for e, (i, j) in enumerate(edges)}
    else:
        # Kinematic frames along the interpolation, once per pair: e_ij and e_ji sweep the
        # same frames when nothing but the commanded interpolation moves the arm.
        items = dict(enumerate(sorted({(int(min(i, j)), int(max(i, j))) for i, j in edges})))
    done = checkpoint.done("swept")

    arm = settings.arm_moments

    def task(e, i, j):
        t = EDGE_TIME_BASE + EDGE_TIME * e
        if video:
            return (e, q[i], q[j], t, background if arm else None)
        g_i = {c: gripper[c][i] for c in cameras}
        g_j = {c: gripper[c][j] for c in cameras}
        ends = None
        if arm:
            arm_at = [
                {c: without_gripper(robot[c][n], gripper[c][n]) for c in cameras} for n in (i, j)
            ]
            ends = (background, *arm_at)
        return (e, q[i], q[j], g_i, g_j, t, settings.frame_step, ends)

    with _bar(len(items), len(done), "swept regions", progress) as bar:

        def store(e, masks):
            i, j = items[e]
            ends = {c: _with_ends(masks[c], gripper[c][i], gripper[c][j]) for c in cameras}
            arms = {f"{c}/arm": masks[f"{c}/arm"] for c in cameras} if arm else {}
            checkpoint.put("swept", e, **ends, **arms)
            bar.update()

        tasks = [task(e, i, j) for e, (i, j) in items.items() if e not in done]
        function = workers.video_task if video else workers.pair_task
        workers.run(function, tasks, store, scenario_yaml, jobs, video=video)
    results = {e: checkpoint.get("swept", e) for e in items}
    if video:
        rows = list(range(len(edges)))
    else:
        index = {pair: e for e, pair in items.items()}
        rows = [index[(int(min(i, j)), int(max(i, j)))] for i, j in edges]

    def stacked(key: str) -> np.ndarray:
        if not rows:
            return np.zeros((0, *gripper[cameras[0]].shape[1:]), np.uint16)
        return np.stack([results[r][key] for r in rows])

    codes = {c: stacked(c) for c in cameras}
    arm_codes = {c: stacked(f"{c}/arm") for c in cameras} if arm else None
    return codes, arm_codes, len(items) - len(done)
