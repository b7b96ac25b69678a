"""The PPS Graph: sampling with Drake's collision checker, percepts, swept regions, the
graph file, and builds that resume (reach paper §II.A-B)."""

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from pps_drake.graph import learning_graph
from pps_drake.graph.build import (
    HAND_IN_VIEW_PIXELS,
    NEAR_SURFACE,
    BuildError,
    BuildSettings,
    build_graph,
)
from pps_drake.graph.percepts import PerceptRenderer, VideoRecorder, kinematic_swept
from pps_drake.graph.pps_graph import PpsGraph
from pps_drake.graph.sampling import sample_around, sample_near_surface
from pps_drake.graph.store import GraphFileError, load_graph
from pps_drake.perception.masks import (
    background_depth,
    background_image,
    surface_gap,
    swept_hull,
    without_gripper,
)
from pps_drake.workcell.collision import FeasibilityChecker
from pps_drake.workcell.experimenter import (
    edges_clearance,
    edges_touching,
    fingertip_positions,
    gripper_down_at,
    robot_plant,
)
from pps_drake.workcell.scenario import LoadScenario, ObjectPlacement


def _cli(*args, **kwargs):
    return subprocess.Popen(
        [sys.executable, "-m", "pps_drake.cli", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kwargs,
    )


def _run(*args):
    process = _cli(*args)
    out, err = process.communicate(timeout=600)
    assert process.returncode == 0, err
    return out


@pytest.fixture(scope="module")
def sampled_200(tmp_path_factory):
    path = tmp_path_factory.mktemp("graphs") / "sampled.h5"
    _run(
        "build-graph",
        "--scenario",
        "reach",
        "--kind",
        "sampled",
        "--nodes",
        "200",
        "--seed",
        "7",
        "--swept",
        "hull",
        "--out",
        str(path),
    )
    return path


@pytest.mark.slow
def test_sampled_graph_of_200_nodes(sampled_200):
    info = json.loads(_run("graph-info", str(sampled_200), "--json"))
    assert {"nodes", "edges", "kind", "seed", "cameras", "digest", "moments"} <= set(info)
    assert info["moments"] is False  # a hull graph has no parts of moves
    assert info["nodes"] == 200 and info["edges"] >= 900
    assert info["kind"] == "sampled" and info["seed"] == 7
    assert info["cameras"] == ["camera0", "camera1", "camera2"]
    graph = load_graph(sampled_200)
    assert info["digest"] == graph.digest()
    # Symmetric, k = 5 nearest neighbours at least before collision checks.
    pairs = {tuple(e) for e in graph.edges.tolist()}
    assert all((j, i) in pairs for i, j in pairs)
    checker = FeasibilityChecker(LoadScenario("reach"))
    assert checker.configs_free(graph.q).all()
    assert np.all(graph.q >= checker.lower) and np.all(graph.q <= checker.upper)


def test_collision_checker_rejects_a_colliding_configuration():
    scenario = LoadScenario("reach")
    checker = FeasibilityChecker(scenario)
    plant = robot_plant(scenario)
    # Fingertips 5 cm down into the table top.
    q_in_table = gripper_down_at(
        plant, [0.65, 0.3, scenario.table_top_height - 0.05], scenario.initial_arm_position
    )
    q_above = gripper_down_at(plant, [0.65, 0.3, scenario.table_top_height + 0.10], q_in_table)
    assert not checker.config_free(q_in_table)
    assert checker.config_free(q_above)
    edge = np.array([[0, 1]])
    assert not checker.edges_free(np.array([q_above, q_in_table]), edge)[0]


@pytest.mark.slow
def test_swept_masks_contain_both_endpoint_gripper_masks(sampled_200):
    graph = load_graph(sampled_200)
    for camera, percepts in graph.cameras.items():
        i, j = graph.edges[:, 0], graph.edges[:, 1]
        assert not np.any(percepts.gripper[i] & ~percepts.swept), camera
        assert not np.any(percepts.gripper[j] & ~percepts.swept), camera
        assert percepts.swept.any(axis=(1, 2)).sum() > 50  # and they are not all empty


def _partial_items(path):
    try:
        with sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=1) as db:
            return db.execute("SELECT COUNT(*) FROM items WHERE stage='swept'").fetchone()[0]
    except sqlite3.Error:
        return 0


@pytest.mark.slow
def test_killed_build_resumes_to_the_same_graph(tmp_path):
    args = [
        "build-graph",
        "--scenario",
        "reach",
        "--kind",
        "sampled",
        "--nodes",
        "24",
        "--seed",
        "3",
        "--swept",
        "exact",
        "--workers",
        "2",
    ]
    whole = tmp_path / "whole.h5"
    _run(*args, "--out", str(whole))
    resumed = tmp_path / "resumed.h5"
    partial = tmp_path / "resumed.h5.partial"
    process = _cli(*args, "--out", str(resumed), start_new_session=True)
    deadline = time.time() + 300
    while _partial_items(partial) < 5 and process.poll() is None and time.time() < deadline:
        time.sleep(0.2)
    assert process.poll() is None, "the build finished before it could be killed"
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()
    assert partial.exists() and not resumed.exists()
    # Without --resume the interrupted work is not overwritten.
    process = _cli(*args, "--out", str(resumed))
    _, err = process.communicate(timeout=60)
    assert process.returncode == 2 and "--resume" in err
    _run(*args, "--out", str(resumed), "--resume")
    assert not partial.exists()
    assert load_graph(resumed).digest() == load_graph(whole).digest()
    assert resumed.read_bytes() == whole.read_bytes()


def test_resume_with_other_settings_is_refused(tmp_path):
    scenario = LoadScenario("reach")
    out = tmp_path / "g.h5"
    partial = tmp_path / "g.h5.partial"
    from dataclasses import asdict, replace

    from pps_drake.graph.build import SWEPT_FORMAT
    from pps_drake.graph.checkpoint import Checkpoint
    from pps_drake.workcell.scenario import DumpScenario

    settings = BuildSettings(nodes=10, seed=1, swept="hull")
    other = LoadScenario("reach", "cameras: {camera0: {width: 80}}")
    began = {"settings": asdict(settings), "scenario": DumpScenario(other)}
    checkpoint = Checkpoint(partial)
    checkpoint.set_meta("identity", json.dumps(began | {"swept_format": SWEPT_FORMAT}))
    checkpoint.close()
    with pytest.raises(BuildError) as error:
        build_graph(scenario, replace(settings, seed=2), out, resume=True)
    message = str(error.value)
    assert "'settings.seed' was 1, now 2" in message
    assert "'scenario.cameras.camera0.width' was 80, now 160" in message
    assert "objects" not in message and len(message) < 600  # the changes, not a dump
    assert partial.exists() and not out.exists()  # nothing lost


def test_learning_graph_has_9_nodes_40_edges_and_video_swept_masks(learning_graph_file):
    graph = load_graph(learning_graph_file)
    assert (graph.num_nodes, graph.num_edges) == (9, 40)
    assert graph.info.kind == "learning" and graph.info.settings["swept"] == "exact"
    differs = 0
    for percepts in graph.cameras.values():
        for e, (i, j) in enumerate(graph.edges):
            swept = percepts.swept[e]
            assert not np.any((percepts.gripper[i] | percepts.gripper[j]) & ~swept)
            # Frames of the simulated motion, not the endpoint hull: they differ.
            hull = swept_hull(percepts.gripper[i], percepts.gripper[j])
            differs += not np.array_equal(swept, hull)
        # The video's parts, in order: their union is the swept region, and the move's
        # start is in an earlier part than its end.
        assert np.array_equal(percepts.moments != 0, percepts.swept)
        for e, (i, j) in enumerate(graph.edges):
            codes = percepts.moments[e]
            last = 1 << (int(codes.max()).bit_length() - 1)
            assert np.all(codes[percepts.gripper[i]] & 1)
            assert np.all(codes[percepts.gripper[j]] & last)
        assert percepts.arm_moments is None  # unless the build is asked for them
    assert differs > 0.9 * 3 * graph.num_edges


@pytest.mark.slow
@pytest.mark.parametrize("sampling", ["hand-in-view", "hand-in-every-view"])
def test_hand_in_view_sampling_keeps_nodes_where_cameras_see_the_gripper(sampling, tmp_path):
    scenario = LoadScenario("reach")
    out = tmp_path / "in_view.h5"
    settings = BuildSettings(nodes=24, seed=5, swept="exact", sampling=sampling, arm_moments=True)
    build_graph(scenario, settings, out, progress=False, jobs=1)
    graph = load_graph(out)
    pixels = np.stack([p.gripper.sum(axis=(1, 2)) for p in graph.cameras.values()])
    seen = pixels >= HAND_IN_VIEW_PIXELS
    assert np.all(seen.all(axis=0) if sampling == "hand-in-every-view" else seen.any(axis=0))
    if sampling == "hand-in-view":  # a camera that misses the gripper is then allowed
        assert not seen.all()
    for percepts in graph.cameras.values():
        assert np.array_equal(percepts.moments != 0, percepts.swept)
    _check_arm_moments(graph)
    with pytest.raises(BuildError, match="sampling 'anywhere'"):
        BuildSettings(sampling="anywhere").check()
    with pytest.raises(BuildError, match="arm_moments needs swept 'exact'"):
        BuildSettings(swept="hull", arm_moments=True).check()


def test_near_surface_sampling_babbles_on_where_the_hand_met_a_surface():
    """After the uniform third, every node is drawn around one kept where the hand was near
    a surface and is near one itself; the same seed gives the same nodes. A stand-in percept
    (the elbow bent past 2.3 rad, about one uniform draw in eight) takes the camera's place."""
    checker = FeasibilityChecker(LoadScenario("grasp"))

    def look(candidates, first):
        return np.ones(len(candidates), bool), candidates[:, 3] > 2.3

    def sample(seed):
        stats = {}
        q = sample_near_surface(checker, 30, np.random.default_rng(seed), look, 1 / 3, 0.3, stats)
        return q, stats

    q, stats = sample(4)
    assert q.shape == (30, 7) and checker.configs_free(q).all()
    assert (q[10:, 3] > 2.3).all() and stats["near"] == int((q[:, 3] > 2.3).sum())
    assert stats["kept"] == 30 and stats["drawn"] > stats["collision_free"] >= 30
    assert np.array_equal(sample(4)[0], q) and not np.array_equal(sample(5)[0], q)


def test_natural_sampling_babbles_around_the_given_postures():
    """Every node lies within a few sigma of one of the postures, is collision free and
    passes ``look``; the same seed gives the same nodes. The stand-in percept keeps the
    nodes whose elbow is bent more than the posture's."""
    checker = FeasibilityChecker(LoadScenario("grasp"))
    postures = learning_graph.load()[0][[0, 4]]

    def look(candidates, first):
        return np.ones(len(candidates), bool), candidates[:, 3] > 1.0

    def sample(seed, sigma=0.1):
        stats = {}
        rng = np.random.default_rng(seed)
        return sample_around(checker, 25, rng, postures, sigma, look, stats), stats

    q, stats = sample(4)
    assert q.shape == (25, 7) and checker.configs_free(q).all() and (q[:, 3] > 1.0).all()
    nearest = np.linalg.norm(q[:, None] - postures[None], axis=2).min(axis=1)
    assert nearest.max() < 0.1 * 6  # within 6 sigma of a posture (7 joints: about 2.6 typical)
    assert stats["kept"] == stats["near"] == 25 and stats["drawn"] >= stats["collision_free"]
    assert np.array_equal(sample(4)[0], q) and not np.array_equal(sample(5)[0], q)
    wide, _ = sample(4, sigma=0.5)
    far = np.linalg.norm(wide[:, None] - postures[None], axis=2).min(axis=1)
    assert np.median(far) > 2 * np.median(nearest)


def test_graph_statistics_of_a_hand_made_graph():
    """Edge lengths and nearest distances in joint space (graph-info's median_edge_rad and
    median_nearest_rad)."""
    q = np.zeros((4, 7))
    q[1, 0], q[2, 0], q[3, 1] = 0.3, 1.0, 2.0
    edges = np.array([[0, 1], [1, 0], [0, 2], [2, 0], [1, 3]])
    graph = PpsGraph(q=q, edges=edges, cameras={}, info=None)
    np.testing.assert_allclose(graph.edge_lengths(), [0.3, 0.3, 1.0, 1.0, np.hypot(0.3, 2.0)])
    np.testing.assert_allclose(graph.nearest_distances(), [0.3, 0.3, 0.7, 2.0])


def test_a_grasp_graph_sampled_near_surfaces_sees_its_hand_near_the_table(tmp_path):
    out = tmp_path / "near.h5"
    settings = BuildSettings(
        nodes=9, seed=2, radius=1.65, swept="none", sampling="hand-near-surface"
    )
    build_graph(LoadScenario("grasp"), settings, out, progress=False, jobs=1)
    graph = load_graph(out)
    percepts = graph.cameras["camera0"]
    assert graph.info.sampled["kept"] == 9 and graph.info.sampled["near"] >= 6
    # The nodes' own views (other image noise than the sampling's) agree on most.
    behind = background_depth(percepts.depth)
    views = zip(percepts.gripper, percepts.depth, strict=True)
    gaps = [surface_gap(g, d, behind) for g, d in views]
    assert sum(gap < NEAR_SURFACE for gap in gaps[3:]) >= 5
    with pytest.raises(BuildError, match="needs a depth camera"):
        reach = BuildSettings(nodes=4, k=2, swept="none", sampling="hand-near-surface")
        build_graph(LoadScenario("reach"), reach, tmp_path / "reach.h5", progress=False, jobs=1)


def test_a_video_keeps_the_arm_moments_when_given_the_background(learning_graph_file):
    """The Learning Graph's arm moments (--arm-moments) come from its videos: against the
    node images' median background, the first part holds the arm at n_i and the last the
    arm at n_j, and the whole arm sweeps more than its gripper."""
    graph = load_graph(learning_graph_file)
    i, j = (int(v) for v in graph.edges[0])
    background = {c: background_image(p.rgb) for c, p in graph.cameras.items()}
    recorder = VideoRecorder(LoadScenario("reach"))
    codes = recorder.swept(graph.q[i], graph.q[j], 0.0, background)
    assert "camera0/arm" not in recorder.swept(graph.q[i], graph.q[j], 0.0)
    for c, percepts in graph.cameras.items():
        arm = codes[f"{c}/arm"]
        arm_i, arm_j = without_gripper(percepts.robot[[i, j]], percepts.gripper[[i, j]])
        assert arm_i.sum() > 100, c
        last = 1 << (int(arm.max()).bit_length() - 1)
        assert np.mean(arm[arm_i] & 1 > 0) > 0.9, c
        assert np.mean(arm[arm_j] & last > 0) > 0.9, c
        assert (arm != 0).sum() > (codes[c] != 0).sum(), c


def test_frame_step_sets_how_finely_a_move_is_split():
    """A sampled graph's moments: one part per pair of consecutive frames, up to 16."""
    renderer = PerceptRenderer(LoadScenario("reach"))
    q_learning, _ = learning_graph.load()
    q_i = q_learning[0]
    q_j = q_i + np.array([0.6, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # 0.6 rad at the shoulder
    g_i, g_j = renderer.gripper_masks(q_i, 0.0), renderer.gripper_masks(q_j, 0.0)
    seen = [c for c in renderer.cameras if g_i[c].any() and g_j[c].any()]
    assert seen
    for step, parts in [(0.2, 3), (0.05, 12), (0.01, 16)]:
        codes = kinematic_swept(renderer, q_i, q_j, g_i, g_j, 0.0, step)
        for c in seen:
            assert int(codes[c].max()).bit_length() == parts, (step, c)
            assert np.all(codes[c][g_i[c]] & 1) and np.all(codes[c][g_j[c]] >> (parts - 1))
    with pytest.raises(BuildError, match="frame_step 0"):
        BuildSettings(frame_step=0).check()


def _check_arm_moments(graph):
    """The arm's parts start and end with the arm (R minus G) at the nodes."""
    for camera, percepts in graph.cameras.items():
        arm = without_gripper(percepts.robot, percepts.gripper)
        for e, (i, j) in enumerate(graph.edges):
            # One recording per pair, in the order of the lower-numbered node's move.
            first, last = (i, j) if i < j else (j, i)
            codes = percepts.arm_moments[e]
            if not codes.any():  # the arm out of this camera's view all along
                assert not arm[first].any() and not arm[last].any(), (camera, e)
                continue
            top = 1 << (int(codes.max()).bit_length() - 1)
            assert np.all(codes[arm[first]] & 1), (camera, e)
            assert np.all(codes[arm[last]] & top), (camera, e)
        # The whole arm sweeps more of the image than its gripper does.
        assert (percepts.arm_moments != 0).sum() > percepts.swept.sum(), camera


@pytest.mark.slow
def test_truncated_foreign_and_damaged_files_fail_clearly(sampled_200, tmp_path):
    data = sampled_200.read_bytes()
    truncated = tmp_path / "truncated.h5"
    truncated.write_bytes(data[: len(data) // 2])
    with pytest.raises(GraphFileError, match="truncated.h5"):
        load_graph(truncated)
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["q"] = np.zeros((3, 7))
    with pytest.raises(GraphFileError, match="attribute 'format'"):
        load_graph(foreign)
    damaged = tmp_path / "damaged.h5"
    damaged.write_bytes(data)
    with h5py.File(damaged, "r+") as f:
        f["q"][0, 0] += 0.1
    with pytest.raises(GraphFileError, match="digest"):
        load_graph(damaged)
    with pytest.raises(GraphFileError, match="no such graph file"):
        load_graph(tmp_path / "missing.h5")


def test_experimenter_finds_the_edges_that_meet_an_object():
    scenario = LoadScenario("reach")
    q, edges = learning_graph.load()
    tips = fingertip_positions(robot_plant(scenario), q)
    # The tall block halfway between the fingertips of the first edge's two nodes.
    i, j = edges[0]
    x, y = (tips[i, :2] + tips[j, :2]) / 2
    touching = edges_touching(scenario, q, edges, "blue_tall_block", ObjectPlacement(x=x, y=y))
    assert touching[0] and touching[graph_edge(edges, j, i)]
    # Edges whose fingertips stay 15 cm or more from it do not meet it.
    far = [
        e
        for e, (a, b) in enumerate(edges)
        if min(np.hypot(*(tips[n, :2] - (x, y))) for n in (a, b)) > 0.15
    ]
    assert far and not touching[far].any()
    # How near each move comes: through the block on the first edge, centimetres away on
    # the far ones, and below zero exactly where the collision checker finds contact.
    block = ObjectPlacement(x=x, y=y)
    clearance = edges_clearance(scenario, q, edges, "blue_tall_block", block, edge_step=0.02)
    assert clearance[0] < 0 and clearance[graph_edge(edges, j, i)] < 0
    assert (clearance[far] > 0.05).all()
    assert np.array_equal(clearance < 0, touching)


def graph_edge(edges, i, j) -> int:
    return int(np.flatnonzero((edges[:, 0] == i) & (edges[:, 1] == j))[0])


@pytest.mark.slow
def test_the_grasp_scenario_builds_its_own_graph_by_default(tmp_path):
    """`build-graph --scenario grasp` with no other flags takes the scenario's graph
    (radius edges, hand near surfaces, no swept regions); flags override it."""
    from pps_drake.graph.build import for_scenario
    from pps_drake.planning.jacobian import jacobian_nodes

    grasp = LoadScenario("grasp")
    settings = for_scenario(grasp)
    assert (settings.nodes, settings.radius, settings.sampling, settings.swept) == (
        3000,
        0.57,
        "natural-near-surface",
        "none",
    )
    assert settings.sigma == 0.35
    assert for_scenario(grasp, k=4).radius is None  # --k alone selects k nearest neighbours
    assert for_scenario(LoadScenario("reach")).radius is None
    path = tmp_path / "grasp.h5"
    _run("build-graph", "--scenario", "grasp", "--nodes", "40", "--seed", "3", "--out", str(path))
    graph = load_graph(path)
    percepts = graph.cameras["camera0"]
    assert percepts.swept is None and percepts.moments is None
    assert graph.info.settings["radius"] == 0.57 and graph.info.sampled["kept"] >= 40
    # Hand in view at every node: a hand centre with depth and a finger direction there.
    assert np.isfinite(percepts.hand_centre).all()
    assert np.isfinite(percepts.finger).all(axis=1).mean() > 0.8
    lengths = np.linalg.norm(graph.q[graph.edges[:, 0]] - graph.q[graph.edges[:, 1]], axis=1)
    assert lengths.max() < 0.57
    info = json.loads(_run("graph-info", str(path), "--json"))
    assert info["median_edge_rad"] == pytest.approx(np.median(lengths))
    assert info["median_nearest_rad"] == pytest.approx(np.median(graph.nearest_distances()))
    ratio = info["jacobian_error_ratio"]
    assert ratio is None or 0 < ratio < 5
    assert info["n_j"] == len(jacobian_nodes(graph.q, percepts.hand_centre, graph.neighbours, 40))
    assert sum(info["degree_histogram"]) == 40


def test_a_plan_starts_in_the_largest_component_not_at_an_isolated_node():
    """The node nearest the start configuration may have no edges (a sampled graph of 98
    components was seen); the start is then the nearest node of the largest component."""
    q = np.array([[0.0] * 7, [0.05] + [0.0] * 6, [1.0] * 7, [1.1] + [1.0] * 6, [1.2] + [1.0] * 6])
    edges = np.array([[0, 1], [1, 0], [2, 3], [3, 2], [3, 4], [4, 3]])
    graph = PpsGraph(q, edges, {}, None)
    assert [c.tolist() for c in graph.components()] == [[2, 3, 4], [0, 1]]
    assert graph.nearest_connected_node(np.zeros(7)) == 2  # not 0: its component is smaller
    alone = PpsGraph(q, edges[2:], {}, None)  # nodes 0 and 1 without edges
    assert [len(c) for c in alone.components()] == [3, 1, 1]
    assert alone.nearest_connected_node(np.full(7, 1.09)) == 3


def test_graph_info_counts_components(learning_graph_file):
    result = subprocess.run(
        [sys.executable, "-m", "pps_drake.cli", "graph-info", str(learning_graph_file), "--json"],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stderr
    info = json.loads(result.stdout)
    assert info["components"] == 1 and info["largest_component"] == 9
