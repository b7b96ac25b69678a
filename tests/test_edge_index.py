"""Whole-graph B and D (``learning.edge_index``) equal the per-edge definitions of
``learning.features`` (reach paper eqs. 9–10), on hand-made masks and a real graph."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from pps_drake.graph.pps_graph import CameraPercepts
from pps_drake.graph.store import load_graph
from pps_drake.learning.edge_index import EdgeIndex, erosion_depth, separating_squares
from pps_drake.learning.features import d_features, d_vector, edge_features
from pps_drake.workcell.experimenter import stand_in_views


def _blobs(rng, shape, count, radius):
    mask = np.zeros(shape, bool)
    yy, xx = np.ogrid[: shape[0], : shape[1]]
    for _ in range(count):
        r, c = rng.integers(0, shape[0]), rng.integers(0, shape[1])
        a, b = rng.uniform(1, radius, 2)
        mask |= ((yy - r) / a) ** 2 + ((xx - c) / b) ** 2 <= 1
    return mask


def test_erosion_depth_is_every_square_erosion_at_once():
    rng = np.random.default_rng(0)
    for trial in range(30):
        mask = _blobs(rng, (40, 50), rng.integers(1, 6), 14)
        if trial % 5 == 0:
            mask[:, :3] = True  # touching the border: outside counts as off the mask
        depth = erosion_depth(mask)
        for s in range(1, 30):
            kernel = np.ones((s, s), np.uint8)
            eroded = cv2.erode(
                mask.astype(np.uint8), kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0
            ).astype(bool)
            assert np.array_equal(eroded, depth >= s), (trial, s)


def test_separating_squares_and_d_on_hand_made_masks():
    rng = np.random.default_rng(1)
    for _ in range(40):
        obj = _blobs(rng, (30, 40), 1, 6)
        swept = _blobs(rng, (30, 40), 3, 12)
        if not np.any(obj & swept):
            continue
        squares = separating_squares(obj, swept, erosion_depth(obj), erosion_depth(swept))
        assert squares == tuple(int(v) for v in d_features(obj, swept)[4:])


def _index_of(masks):
    e = len(masks)
    shape = masks.shape[1:]
    dummy = np.zeros((1, *shape), bool)
    percepts = CameraPercepts(
        rgb=np.zeros((1, *shape, 3), np.uint8), gripper=dummy, robot=dummy, swept=masks
    )
    return EdgeIndex.from_cameras({"c": percepts}), e


def test_whole_graph_d_equals_per_edge_d_with_wide_swept_regions():
    """Swept regions far larger than the object, so that G's erosion depth at the object
    needs more than the first window around it."""
    rng = np.random.default_rng(2)
    for shape in ((120, 160), (37, 45)):  # rows of whole bytes and not
        masks = np.stack([_blobs(rng, shape, 2, shape[0] // 2) for _ in range(25)])
        masks[0] = True  # the whole image: deeper than any window
        index, e = _index_of(masks)
        assert np.array_equal(index.sizes["c"], masks.reshape(e, -1).sum(axis=1))
        for _ in range(5):
            obj = {"c": _blobs(rng, shape, 1, 5)}
            fast = index.d_matrix(obj, ["c"])
            slow = np.array([d_vector({"c": masks[k]}, obj, ["c"]) for k in range(e)])
            assert np.array_equal(fast, slow)


@pytest.mark.parametrize("margin", [1, 2, 3, 5])
def test_whole_graph_d_is_exact_at_every_window_width(monkeypatch, margin):
    """With first windows this narrow, squares of every size meet the window's edge, so
    each edge is read again, some of them several times (the exactness bound of
    ``EdgeIndex._squares``)."""
    from pps_drake.learning import edge_index

    monkeypatch.setattr(edge_index, "MARGIN", margin)
    rng = np.random.default_rng(5)
    shape = (48, 64)
    masks = np.stack([_blobs(rng, shape, 2, 20) for _ in range(30)])
    masks[1] = False
    masks[1, 5:40, 10:45] = True  # a square whose side the windows must find exactly
    index, e = _index_of(masks)
    for _ in range(6):
        obj = {"c": _blobs(rng, shape, 1, 4)}
        fast = index.d_matrix(obj, ["c"])
        slow = np.array([d_vector({"c": masks[k]}, obj, ["c"]) for k in range(e)])
        assert np.array_equal(fast, slow)


@pytest.fixture(scope="module")
def graph(learning_graph_file):
    return load_graph(learning_graph_file)


def test_whole_graph_b_and_d_equal_per_edge_on_a_real_graph(graph):
    index = EdgeIndex.of(graph)
    assert EdgeIndex.of(graph) is index
    cameras = sorted(graph.cameras)
    rng = np.random.default_rng(3)
    met = 0
    for node, radius in zip(
        rng.choice(graph.num_nodes, 4, replace=False), (3, 4, 6, 9), strict=True
    ):
        views = stand_in_views(graph, int(node), radius)
        views[cameras[0]] = np.zeros_like(views[cameras[0]])  # one camera does not see it
        fast_b = index.features(views)
        fast_d = index.d_matrix(views, cameras)
        for e in range(graph.num_edges):
            p = {c: graph.cameras[c] for c in cameras}
            swept = {c: p[c].swept[e] for c in cameras}
            moments = {c: p[c].moments[e] for c in cameras} if index.moments else None
            arm = {c: p[c].arm_moments[e] for c in cameras} if index.arm else None
            assert fast_b[e] == edge_features(swept, moments, views, arm), e
            assert np.array_equal(fast_d[e], d_vector(swept, views, cameras)), e
        met += sum(bool(b) for b in fast_b)
    assert met > 0  # some edges meet the stand-ins


def _reference_plan(graph, start, objects, table, model, cameras):
    """T* (eq. 15) the straightforward way: every edge's B and D by the per-edge
    definitions, the edge costs by math.log, Dijkstra over them, near-ties (within a
    factor 0.9) to the final edge of most synchronous cover (the planner before the
    whole-graph index)."""
    import math

    import networkx as nx

    p = graph.cameras

    def b_of(e, views):
        swept = {c: p[c].swept[e] for c in cameras}
        moments = (
            {c: p[c].moments[e] for c in cameras} if p[cameras[0]].moments is not None else None
        )
        return edge_features(swept, moments, views, None)

    def p_bump(views):
        b = [b_of(e, views) for e in range(graph.num_edges)]
        rows = [
            d_vector({c: p[c].swept[e] for c in cameras}, views, cameras)
            for e in range(graph.num_edges)
        ]
        return model.p_bump(np.array(rows), np.array([table.prior(x) for x in b])), b

    p_t, b = p_bump(objects[0])
    p_o, _ = p_bump(objects[1])
    from pps_drake.planning.reach import candidate_final_edges

    final = candidate_final_edges(b, table)
    tiny = 1e-300
    topology = nx.DiGraph()
    for e, (i, j) in enumerate(graph.edges):
        cost = -math.log(max(1 - p_t[e], tiny)) - math.log(max(1 - p_o[e], tiny))
        topology.add_edge(int(i), int(j), e=e, cost=cost)
    lengths, paths = nx.single_source_dijkstra(topology, start, weight="cost")
    scored = [
        (
            lengths[int(graph.edges[e, 0])]
            - math.log(max(p_t[e], tiny))
            - math.log(max(1 - p_o[e], tiny)),
            e,
        )
        for e in final
        if int(graph.edges[e, 0]) in lengths
    ]
    if not scored:
        return None, len(final)
    cost = min(scored)[0]
    if p[cameras[0]].moments is None:
        return min(scored)[1], len(final)
    from pps_drake.learning.features import synchronous_cover

    def cover(e):
        return synchronous_cover({c: p[c].moments[e] for c in cameras if c in b[e]}, objects[0])

    near = [(c, e) for c, e in scored if c <= cost - math.log(0.9)]  # near-ties: most cover
    return max(near, key=lambda s: (cover(s[1]), -s[0], -s[1]))[1], len(final)


def test_plans_equal_the_straightforward_planner(graph):
    """On the real graph, with a Naive Bayes model fitted to its own D rows, T*'s final edge
    and E* are those of the per-edge planner for random stand-in objects."""
    import networkx as nx

    from pps_drake.learning.bump_table import BumpTable
    from pps_drake.learning.naive_bayes import GaussianNaiveBayes
    from pps_drake.planning.reach_avoid import plan_reach

    cameras = sorted(graph.cameras)
    index = EdgeIndex.of(graph)
    rng = np.random.default_rng(4)
    nodes = rng.integers(0, graph.num_nodes, 12)
    radii = rng.integers(3, 9, 12)
    views = [stand_in_views(graph, int(n), int(r)) for n, r in zip(nodes, radii, strict=True)]
    rows = np.concatenate([index.d_matrix(v, cameras) for v in views[:4]])
    y = rows[:, 0::7].sum(axis=1) > 0  # stand-in labels: the edge met the object
    model = GaussianNaiveBayes.fit(rows + rng.normal(0, 0.01, rows.shape), y)
    table = BumpTable()
    for v in views[:4]:
        for e, b in enumerate(index.features(v)):
            table.record(b, bool(b) and e % 3 == 0)
    topology = graph.to_networkx()
    compared = 0
    for k in range(4, 12, 2):
        objects = [views[k], views[k + 1]]
        plan = plan_reach(index, topology, graph.edges, 0, objects, table, model, cameras)
        final, candidates = _reference_plan(graph, 0, objects, table, model, cameras)
        assert plan.info["candidates"] == candidates
        assert (plan.trajectory[-1] if plan.trajectory else None) == final
        compared += final is not None
    assert compared >= 2
    assert isinstance(topology, nx.DiGraph)
