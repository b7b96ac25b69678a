"""Building a PPS Graph, resumably (reach paper §II.A–B; grasp paper §II.A).

Stages: nodes (sampled with the collision checker, or the Learning Graph's recorded poses),
edges (k nearest neighbours made symmetric, colliding ones dropped; or a distance
threshold; or the Learning Graph's recorded edges), node percepts, swept regions, and the
robot segments. Every finished node or edge is committed to a SQLite checkpoint beside the
output file, so a build stopped by Ctrl-C or kill loses at most the item in progress and
``resume=True`` finishes it. The graph file is written once, at the end.
"""

from __future__ import annotations

import contextlib
import functools
import io
import json
import os
import sqlite3
import time
from dataclasses import asdict, dataclass, field
from importlib import metadata
from pathlib import Path

import numpy as np

from pps_drake.files import hold_lock
from pps_drake.graph import learning_graph, workers
from pps_drake.graph.percepts import FRAME_STEP
from pps_drake.graph.pps_graph import KINDS, SWEPT_METHODS, CameraPercepts, GraphInfo, PpsGraph
from pps_drake.graph.sampling import (
    drop_colliding_edges,
    knn_edges,
    radius_edges,
    sample_around,
    sample_near_surface,
    sample_nodes,
)
from pps_drake.graph.store import save_graph
from pps_drake.perception.masks import (
    background_depth,
    background_image,
    finger_vector,
    robot_segments,
    surface_gap,
    swept_hull,
    without_depth_edges,
    without_gripper,
)
from pps_drake.progress import bar as progress_bar
from pps_drake.workcell.collision import FeasibilityChecker
from pps_drake.workcell.scenario import DumpScenario, GraphDefaults, Scenario

# Time stamps (s) at which items are rendered: they fix each item's image noise.
NODE_TIME = 1.0
SAMPLING = (
    "uniform",
    "hand-in-view",
    "hand-in-every-view",
    "hand-near-surface",
    "natural-near-surface",
)
# "hand-near-surface": the share of nodes drawn uniformly (kept where the hand is in view)
# before babbling goes on around the nodes where the hand is seen near a surface, the
# normal step (rad per joint) of those draws, and the surface gap (m) that counts as near.
NEAR_EXPLORE = 1 / 3
NEAR_SIGMA = 0.3
NEAR_SURFACE = 0.2
# What a sampled graph records of its sampling (GraphInfo.sampled); "near" for
# hand-near-surface only.
SAMPLED_COUNTS = ("drawn", "collision_free", "kept", "near")
SWEPT_FORMAT = "moments"  # what a checkpoint's swept items hold (CameraPercepts.moments)
HAND_IN_VIEW_PIXELS = 20
CANDIDATE_TIME_BASE = 1.0e8  # time stamps of candidate views, after every other item's
CANDIDATE_TIME = 0.5
EDGE_TIME_BASE = 1.0e5
EDGE_TIME = 10.0


class BuildError(RuntimeError):
    """A build that cannot start or resume; the message says what to do."""


@dataclass
class BuildSettings:
    """What the graph is made of. ``nodes`` applies to sampled graphs; ``radius`` (rad), when
    set, replaces the k-nearest-neighbour rule (the grasp paper's variant). ``swept``:
    "exact", "hull", or "none" for a graph planned from node percepts alone (grasp paper).
    A scenario's own choices are ``Scenario.graph`` (``for_scenario``)."""

    kind: str = "sampled"
    nodes: int = 1001
    k: int = 5
    radius: float | None = None
    swept: str = "exact"
    seed: int = 0
    # "uniform" (Experiment 1); "hand-in-view": a sample is kept only where the agent sees
    # its own gripper in at least one camera (G(I) of HAND_IN_VIEW_PIXELS or more);
    # "hand-in-every-view": only where it sees it in every camera; "hand-near-surface":
    # most nodes where a depth camera sees the hand near the surface beneath it
    # (sample_near_surface, perception.masks.surface_gap); "natural-near-surface": every
    # node babbled within ``sigma`` rad of the Learning Graph's postures, where a depth
    # camera sees the hand near the surface beneath it (sample_around).
    sampling: str = "uniform"
    sigma: float = GraphDefaults.sigma
    # Also keep the moments of the rest of the robot (CameraPercepts.arm_moments), from
    # which the agent adds learning.features.ARM_CONTACT to its feature sets.
    arm_moments: bool = False
    # rad between the kinematic frames a sampled graph's swept regions and moments are
    # made from (graph.percepts.interpolation_frames); the Learning Graph's come from videos.
    frame_step: float = FRAME_STEP

    def check(self) -> None:
        if self.kind not in KINDS:
            raise BuildError(f"kind {self.kind!r}: expected one of {KINDS}")
        if self.swept not in SWEPT_METHODS:
            raise BuildError(f"swept {self.swept!r}: expected one of {SWEPT_METHODS}")
        if self.kind == "sampled" and self.nodes < 2:
            raise BuildError(f"nodes {self.nodes}: a sampled graph needs at least 2")
        if self.sampling not in SAMPLING:
            raise BuildError(f"sampling {self.sampling!r}: expected one of {SAMPLING}")
        if self.k < 1:
            raise BuildError(f"k {self.k}: expected at least 1")
        if self.kind == "sampled" and self.radius is None and self.k >= self.nodes:
            raise BuildError(
                f"k {self.k}: a node of {self.nodes} has only {self.nodes - 1} others to join; "
                f"expected k below nodes"
            )
        if self.radius is not None and not self.radius > 0:
            raise BuildError(f"radius {self.radius}: expected a positive distance (rad)")
        if self.arm_moments and self.swept != "exact":
            raise BuildError(f"arm_moments needs swept 'exact', not {self.swept!r}")
        if not self.sigma > 0:
            raise BuildError(f"sigma {self.sigma}: expected a positive angle (rad)")
        if not self.frame_step > 0:
            raise BuildError(f"frame_step {self.frame_step}: expected a positive angle (rad)")


def for_scenario(scenario: Scenario, **overrides) -> BuildSettings:
    """The settings of ``scenario``'s own graph (``Scenario.graph``), with ``overrides``
    (None values ignored). A ``k`` given without a ``radius`` selects the k-nearest-neighbour
    rule even where the scenario joins nodes by radius."""
    given = {key: value for key, value in overrides.items() if value is not None}
    defaults = scenario.graph
    if "k" in given and "radius" not in given:
        given["radius"] = None
    settings = BuildSettings(
        nodes=defaults.nodes,
        k=defaults.k,
        radius=defaults.radius or None,
        sampling=defaults.sampling,
        swept=defaults.swept,
        sigma=defaults.sigma,
    )
    for key, value in given.items():
        setattr(settings, key, value)
    return settings


@dataclass
class BuildReport:
    path: Path
    digest: str
    nodes: int
    edges: int
    dropped_edges: int
    seconds: dict[str, float] = field(default_factory=dict)
    items_per_second: dict[str, float] = field(default_factory=dict)


def _pack(**arrays) -> bytes:
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **{k: v for k, v in arrays.items() if v is not None})
    return buffer.getvalue()


def _unpack(blob: bytes) -> dict[str, np.ndarray]:
    with np.load(io.BytesIO(blob)) as data:
        return {k: data[k] for k in data.files}


class Checkpoint:
    """Finished items of a build, one committed row each."""

    def __init__(self, path: Path):
        self.path = path
        with self._readable():
            self._db = sqlite3.connect(path)
            self._db.execute("PRAGMA synchronous=NORMAL")
            self._db.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)")
            self._db.execute(
                "CREATE TABLE IF NOT EXISTS items (stage TEXT, idx INTEGER, blob BLOB, "
                "PRIMARY KEY (stage, idx))"
            )
            self._db.commit()
            self._db.execute("SELECT count(*) FROM items").fetchone()  # reads every page

    @contextlib.contextmanager
    def _readable(self):
        """A checkpoint sqlite cannot read (truncated, overwritten) is a BuildError that
        says what to do, not a traceback."""
        try:
            yield
        except (sqlite3.DatabaseError, ValueError, OSError) as e:
            raise BuildError(
                f"{self.path}: not a readable build checkpoint ({e}); delete it and build "
                "again without --resume"
            ) from None

    def meta(self, key: str) -> str | None:
        with self._readable():
            row = self._db.execute("SELECT value FROM meta WHERE key=?", (key,)).fetchone()
        return row[0] if row else None

    def set_meta(self, key: str, value: str) -> None:
        self._db.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, value))
        self._db.commit()

    def done(self, stage: str) -> set[int]:
        with self._readable():
            rows = self._db.execute("SELECT idx FROM items WHERE stage=?", (stage,))
            return {r[0] for r in rows}

    def get(self, stage: str, idx: int) -> dict[str, np.ndarray]:
        with self._readable():
            row = self._db.execute(
                "SELECT blob FROM items WHERE stage=? AND idx=?", (stage, idx)
            ).fetchone()
            return _unpack(row[0])

    def put(self, stage: str, idx: int, **arrays) -> None:
        self._db.execute(
            "INSERT OR REPLACE INTO items VALUES (?, ?, ?)", (stage, idx, _pack(**arrays))
        )
        self._db.commit()

    def close(self) -> None:
        self._db.close()


def _versions() -> dict[str, str]:
    names = ("pps_drake", "drake", "numpy", "opencv-python-headless", "h5py")
    versions = {}
    for name in names:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "unknown"
    return versions


def _open_checkpoint(out: Path, resume: bool, identity: dict) -> Checkpoint:
    partial = out.with_name(out.name + ".partial")
    if partial.exists() and not resume:
        raise BuildError(
            f"{partial} holds an interrupted build of {out}: "
            "pass --resume to finish it, or delete it"
        )
    if out.is_dir():
        raise BuildError(f"{out} is a directory; --out names the graph file (.h5) to write")
    if out.exists() and not partial.exists():
        raise BuildError(f"{out} already exists; remove it or choose another --out")
    checkpoint = Checkpoint(partial)
    stored = checkpoint.meta("identity")
    if stored is None:
        checkpoint.set_meta("identity", json.dumps(identity, sort_keys=True))
    else:
        previous = json.loads(stored)
        for key in identity:
            if previous.get(key) != identity[key]:
                checkpoint.close()
                raise BuildError(
                    f"{partial} was started with a different {key} "
                    f"({previous.get(key)!r} != {identity[key]!r}); resume with the same settings"
                )
    return checkpoint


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


def _nodes_and_edges(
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


def _bar(total: int, done: int, desc: str, progress: bool):
    return progress_bar(total, done, desc, progress, unit="item")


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
            return BuildError(
                f"--out {given}: {why}; wait for that build to end, or choose another --out"
            )

        with hold_lock(out.with_name(out.name + ".lock"), refusal):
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
    checkpoint = _open_checkpoint(out, resume, identity)
    seconds: dict[str, float] = {}
    counts: dict[str, int] = {}

    start = time.perf_counter()
    try:
        q, edges, dropped, sampled = _nodes_and_edges(
            scenario, settings, checkpoint, jobs, progress
        )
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
