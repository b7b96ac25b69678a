"""Grasp planning (grasp paper §IV, §V.B–D, eqs. 1–4) and the local Jacobian on hand-made arrays."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pps_drake.planning import grasp as g
from pps_drake.planning import jacobian as jac

R2, R5 = math.sqrt(2), math.sqrt(5)


def test_interval_iou_and_overlap():
    assert g.depth_interval_iou((0, 2), (1, 3)) == pytest.approx(1 / 3)
    assert g.depth_interval_iou((0, 4), (1, 2)) == pytest.approx(0.25)
    assert g.depth_interval_iou((0, 1), (2, 3)) == 0.0
    assert g.depth_interval_iou((0, 1), (1, 2)) == 0.0 and g.intervals_overlap((0, 1), (1, 2))
    assert g.depth_interval_iou((1, 1), (1, 1)) == 1.0
    assert g.depth_interval_iou((1, 1), (0, 2)) == 0.0
    assert g.depth_interval_iou(None, (0, 1)) == 0.0 and not g.intervals_overlap((0, 1), None)
    assert not g.intervals_overlap((0, 1), (1.5, 2))


def _scene():
    """Target t = rows 1–2, cols 2–3; I_0 there is 1.0 in col 2, 1.25 in col 3, NaN at (2,2)."""
    H, W, N = 5, 6, 6
    t = np.zeros((H, W), bool)
    t[1:3, 2:4] = True
    now = np.full((H, W), 9.0, np.float32)  # outside the target: must be ignored
    now[1:3, 2], now[1:3, 3], now[2, 2] = 1.0, 1.25, np.nan
    grip = np.zeros((N, H, W), bool)
    depth = np.full((N, H, W), 1.0, np.float32)
    grip[0, 0, 0:2] = True  # misses the target
    grip[1, 1:3, 2:4], depth[1] = True, 3.0  # overlaps in the image, disjoint in depth
    grip[2, 1:3, 2:4] = True  # no valid depth of its own there
    depth[2, 1:3, 2], depth[2, 1:3, 3] = np.nan, 0.0
    grip[3, 1, 2:4] = True  # D(p)=[1, 1.5], D(I0)=[1, 1.25]: IoU 0.25/0.5
    depth[3, 1, 3] = 1.5
    grip[4, 1:3, 1:4] = True  # D(p)=[1.125, 1.5] (col 1 is outside t), D(I0)=[1, 1.25]
    depth[4, 1:3, 1], depth[4, 1, 2], depth[4, 2, 3] = 0.5, 1.125, 1.5
    depth[4, 1, 3], depth[4, 2, 2] = 1.25, 1.25
    grip[5, 2, 2] = True  # valid p, but I_0 has no valid depth there
    return grip, depth, t, now


def test_reach_candidates_by_hand():
    cand, score = g.reach_candidates(*_scene())
    assert cand.dtype == np.int64 and cand.tolist() == [3, 4]
    # node 3: |[1,1.25]| / |[1,1.5]| = 0.5; node 4: |[1.125,1.25]| / |[1,1.5]| = 0.25
    np.testing.assert_allclose(score, [0.5, 0.25])
    assert g.final_node(cand, score) == 3


def test_reach_candidates_match_naive_loop():
    rng = np.random.default_rng(1)
    N, H, W = 60, 12, 16
    grip = rng.random((N, H, W)) < 0.15
    depth = rng.uniform(0.8, 1.2, (N, H, W)).astype(np.float32)
    depth[rng.random((N, H, W)) < 0.3] = np.nan
    t = np.zeros((H, W), bool)
    t[3:8, 5:11] = True
    now = rng.uniform(1.05, 1.1, (H, W)).astype(np.float32)

    def D(img, m):
        v = img[m]
        v = v[np.isfinite(v) & (v > 0)]
        return (float(v.min()), float(v.max())) if v.size else None

    want = {}
    for i in range(N):
        a, b = D(depth[i], grip[i] & t), D(now, grip[i] & t)
        if g.intervals_overlap(a, b):
            want[i] = g.depth_interval_iou(a, b)
    cand, score = g.reach_candidates(grip, depth, t, now, chunk=7)
    assert 0 < len(want) < N and cand.tolist() == sorted(want)
    np.testing.assert_allclose(score, [want[i] for i in cand], rtol=1e-6)


def test_final_node_ties_and_empty():
    assert g.final_node(np.array([2, 5, 7]), np.array([0.3, 0.9, 0.9])) == 5
    assert g.final_node(np.zeros(0, np.int64), np.zeros(0)) is None


def test_alignment_eq3():
    x, o = np.array([1.0, 0, 0]), np.zeros(3)
    assert g.alignment(x, 2 * x, o, x, 3 * x) == pytest.approx(1.0)
    assert g.alignment(x, -x, o, x, 3 * x) == pytest.approx(-1.0)
    # v_p=(1,0,0), v_f=(1,1,0), v_pf=(2,1,0), v_pt=(3,1,1): p-f = 1/√2 is the smallest
    args = (x, np.array([1.0, 1, 0]), o, np.array([2.0, 1, 0]), np.array([3.0, 1, 1]))
    cos = g.pairwise_cosines(*args)
    assert cos["p-f"] == pytest.approx(1 / R2) and cos["p-pf"] == pytest.approx(2 / R5)
    assert cos["pf-pt"] == pytest.approx(7 / math.sqrt(55))
    assert cos["ft-p"] == pytest.approx(1 / R2)  # v_ft = (1,0,1)
    assert set(cos) == {"p-f", "p-pf", "p-pt", "f-pf", "f-pt", "pf-pt"} | {
        "ft-p",
        "ft-f",
        "ft-pf",
        "ft-pt",
    }
    assert g.alignment(*args) == pytest.approx(1 / R2)
    assert g.alignment(x, x, o, o, 3 * x) == -math.inf  # v_pf = 0
    assert g.alignment(x, np.array([np.nan, 0, 0]), o, x, 3 * x) == -math.inf
    assert math.isnan(g.cosine_similarity(o, x))


def test_best_aligned_edge_excludes_candidate_neighbours():
    nan = np.nan
    centres = np.array([[0, 0, 0], [1, 0, 0], [0.5, 0, 0], [nan] * 3, [-0.5, -0.5, 0]])
    fingers = np.array([[1, 1, 0], [1, 0, 0], [1, 0, 0], [1, 0, 0], [1, 0, 0]], float)
    c_t = np.array([10.0, 0, 0])
    nbrs = {1: [0, 2, 3], 2: [1, 4]}
    # 2→1 would be perfectly aligned but 2 is a candidate; 3→1 has no centre;
    # 0→1 scores 1/√2; 4→2 scores min(cos(v_p, v_pf=(1,.5,0))) = 2/√5.
    best = g.best_aligned_edge(np.array([1, 2]), nbrs, centres, fingers, c_t)
    assert best[:2] == (4, 2) and best[2] == pytest.approx(2 / R5)
    best = g.best_aligned_edge(np.array([1]), lambda n: nbrs[n], centres, fingers, c_t)
    assert best[:2] == (2, 1) and best[2] == pytest.approx(1.0)
    assert g.best_aligned_edge(np.array([1, 2, 4]), nbrs, centres, fingers, c_t)[:2] == (0, 1)
    assert g.best_aligned_edge(np.array([1, 2, 0, 4]), nbrs, centres, fingers, c_t) is None


def test_depth_scale_and_scaled():
    c = np.array([[0, 0, 1.0], [60, 20, 1.2], [np.nan, 5, 3.0]])
    k = g.depth_scale(c)  # std u = 30, std v = 10, std d = 0.1 → 20 / 0.1
    assert k == pytest.approx(200.0)
    s = g.scaled(c, k)
    np.testing.assert_allclose(s[:2], [[0, 0, 200], [60, 20, 240]])
    np.testing.assert_allclose(g.scaled(np.array([1.0, 2, 0.5]), 4.0), [1, 2, 2])
    assert c[0, 2] == 1.0  # not modified in place
    with pytest.raises(ValueError):
        g.depth_scale(np.array([[0, 0, 1.0], [5, 5, 1.0]]))


def test_local_jacobian_recovers_map():
    rng = np.random.default_rng(0)
    J = rng.normal(size=(7, 3))
    dQ = rng.normal(scale=0.1, size=(10, 7))
    np.testing.assert_allclose(jac.local_jacobian(dQ, dQ @ J), J, atol=1e-10)
    noisy = jac.local_jacobian(dQ, dQ @ J + rng.normal(scale=1e-4, size=(10, 3)))
    assert not np.allclose(noisy, J, atol=1e-8) and np.allclose(noisy, J, atol=0.05)
    with pytest.raises(ValueError, match="m = 6"):
        jac.local_jacobian(dQ[:6], dQ[:6] @ J)
    bad = dQ @ J
    bad[3, 1] = np.nan
    with pytest.raises(ValueError):
        jac.local_jacobian(dQ, bad)
    flat = dQ.copy()
    flat[:, 6] = flat[:, 5]
    with pytest.raises(ValueError, match="rank"):
        jac.local_jacobian(flat, flat @ J)


def test_node_jacobian_and_n_j():
    rng = np.random.default_rng(2)
    J = rng.normal(size=(7, 3))
    q = rng.normal(size=(12, 7))
    centres = q @ J + 5.0
    centres[5] = np.nan
    adj = {0: range(1, 12), 1: [0, 2, 3, 4, 5, 6, 7], 2: [0, 1, 3, 4, 6, 7, 8], 5: range(12)}
    np.testing.assert_allclose(jac.node_jacobian(q, centres, 0, adj[0]), J, atol=1e-10)
    with pytest.raises(ValueError, match="m = 6"):  # node 5 has no centre, so 6 remain
        jac.node_jacobian(q, centres, 1, adj[1])
    with pytest.raises(ValueError):
        jac.node_jacobian(q, centres, 5, adj[5])
    assert jac.jacobian_nodes(q, centres, lambda i: adj.get(i, [0]), 12).tolist() == [0, 2]


def test_jacobian_error_ratio_is_zero_for_a_linear_hand_and_grows_with_curvature():
    rng = np.random.default_rng(4)
    J = rng.normal(size=(7, 3))
    q = rng.normal(scale=0.3, size=(40, 7))
    everyone = {i: [j for j in range(40) if j != i] for i in range(40)}
    linear = q @ J
    assert jac.jacobian_error_ratio(q, linear, range(40), everyone) == pytest.approx(0, abs=1e-9)
    # A hand that moves as a curve of q: the nearest neighbour's prediction errs, the more the
    # farther apart the neighbourhood.
    ratios = [
        jac.jacobian_error_ratio(s * q, np.sin(3 * s * q) @ J, range(40), everyone)
        for s in (0.2, 1.0)
    ]
    assert 0 < ratios[0] < 0.1 < ratios[1]
    # Too few neighbours (7 leave 6 to fit Ĵ once one is held out) or no centre: undefined.
    few = {i: [j for j in range(8) if j != i] for i in range(8)}
    assert math.isnan(jac.jacobian_error_ratio(q[:8], linear[:8], range(8), few))
    unseen = linear.copy()
    unseen[:] = np.nan
    assert math.isnan(jac.jacobian_error_ratio(q, unseen, range(40), everyone))


def test_jacobian_target_eq4():
    rng = np.random.default_rng(3)
    J = rng.normal(size=(7, 3))
    q_p, v_pt = rng.normal(size=7), np.array([0.3, -0.2, 0.5])
    dq = jac.jacobian_target(q_p, v_pt, J) - q_p
    np.testing.assert_allclose(dq @ J, v_pt, atol=1e-12)
    z = np.linalg.svd(J)[0][:, 3:].T  # rows z with z J = 0: other solutions dq + z
    np.testing.assert_allclose(z @ J, 0, atol=1e-12)
    np.testing.assert_allclose(z @ dq, 0, atol=1e-12)  # so dq is the minimum-norm one
    assert all(np.linalg.norm(dq + r) > np.linalg.norm(dq) for r in z)
    lo, hi = q_p - 0.01, q_p + 0.01
    clipped = jac.jacobian_target(q_p, v_pt, J, lo, hi)
    np.testing.assert_allclose(clipped, np.clip(q_p + dq, lo, hi))
    assert np.all(clipped >= lo) and np.all(clipped <= hi) and np.any(clipped == hi)


def _curved_hand(q: np.ndarray, J: np.ndarray) -> np.ndarray:
    """A hand point that moves as a curve of the configuration, as a real arm's does."""
    return np.sin(q) @ J


def test_local_models_predict_off_the_graph_and_refine_eq4():
    rng = np.random.default_rng(5)
    J = rng.normal(size=(7, 3))
    q = rng.uniform(-1, 1, size=(400, 7))
    points = _curved_hand(q, J)
    gaps = np.linalg.norm(q[:, None] - q[None], axis=2)
    neighbours = {i: np.flatnonzero((gaps[i] < 1.2) & (gaps[i] > 0)) for i in range(400)}
    nodes = jac.jacobian_nodes(q, points, neighbours, 400)
    assert len(nodes) > 300
    # A linear hand: every node's model is exact, so the blend is too and one step lands.
    linear = jac.LocalModels(q, q @ J, nodes, neighbours)
    x, c_t = rng.uniform(-0.5, 0.5, 7), np.array([0.2, -0.1, 0.3])
    c, J_x = linear.predict(x)
    np.testing.assert_allclose(c, x @ J, atol=1e-9)
    np.testing.assert_allclose(J_x, J, atol=1e-9)
    np.testing.assert_allclose(linear.refine(x, c_t) @ J, c_t, atol=1e-9)
    # A curved hand: eq. 4 from a node misses where the node's model bends away; one step
    # of the models nearest where it landed comes closer, for most targets.
    models = jac.LocalModels(q, points, nodes, neighbours)
    misses = []
    for _ in range(30):
        n_p = int(rng.choice(nodes))
        c_t = points[n_p] + rng.normal(scale=1.5, size=3)
        x = jac.jacobian_target(q[n_p], c_t - points[n_p], models.jacobian(n_p))
        refined = models.refine(x, c_t)
        misses.append([np.linalg.norm(_curved_hand(y, J) - c_t) for y in (x, refined)])
    misses = np.array(misses)
    before, after = np.median(misses, axis=0)
    assert after < 0.95 * before and np.mean(misses[:, 1] < misses[:, 0]) > 0.6
    # The nearest nodes first, their distances with them; the bounds clip the step.
    near, dist = models.nearest(q[nodes[3]], 3)
    assert near[0] == nodes[3] and dist[0] == 0 and np.all(np.diff(dist) >= 0)
    lo, hi = q.min(axis=0), q.max(axis=0)
    bounded = jac.LocalModels(q, points, nodes, neighbours, lo, hi)
    far = bounded.refine(q[nodes[0]], points[nodes[0]] + 50.0)
    assert np.all(far >= lo) and np.all(far <= hi)
    with pytest.raises(ValueError, match="N_J is empty"):
        jac.LocalModels(q, points, np.array([], int), neighbours)


def test_a_posture_is_drawn_towards_in_the_null_space_alone():
    rng = np.random.default_rng(6)
    J = rng.normal(size=(7, 3))
    dq = rng.normal(size=7)
    inside = jac.null_space(J, dq)
    np.testing.assert_allclose(inside @ J, 0, atol=1e-12)  # no change of the hand's point
    np.testing.assert_allclose(jac.null_space(J, inside), inside, atol=1e-12)  # a projection
    assert 0 < np.linalg.norm(inside) < np.linalg.norm(dq)
    q, seen, c_t = rng.normal(size=7), np.zeros(3), np.array([0.3, -0.2, 0.1])
    posture = q + rng.normal(size=7)
    plain = jac.servo_step(q, seen, c_t, J, 0.5, 10.0)
    drawn = jac.servo_step(q, seen, c_t, J, 0.5, 10.0, posture=posture)
    # The hand's point moves as before; the arm comes nearer the posture.
    np.testing.assert_allclose((drawn - q) @ J, (plain - q) @ J, atol=1e-12)
    assert np.linalg.norm(drawn - posture) < np.linalg.norm(plain - posture)
    capped = jac.servo_step(q, seen, c_t, J, 0.5, 0.05, posture=posture)
    assert np.linalg.norm(capped - q) == pytest.approx(0.05)


def test_tip_points_lie_half_a_finger_vector_ahead():
    c = np.array([[10.0, 20.0, 1.0], [0.0, 0.0, 0.5]])
    v = np.array([[4.0, -2.0, 0.1], [np.nan, 0.0, 0.0]])
    tips = g.tip_points(c, v)
    assert tips[0] == pytest.approx([12.0, 19.0, 1.05])
    assert np.isnan(tips[1, 0])
    ends = g.finger_ends(c, v)  # eq. 4's point: as far again beyond the tips' centre
    assert ends[0] == pytest.approx([14.0, 18.0, 1.1])
    assert ends[0] - tips[0] == pytest.approx(tips[0] - c[0])


def test_servo_steps_converge_where_one_eq4_step_misses():
    """A hand whose image-space response is not linear: one eq.-4 step from the local Ĵ
    lands off target; the same Ĵ, applied again after every look, brings the hand there."""
    rng = np.random.default_rng(3)
    A = rng.normal(size=(7, 3))

    def seen(q):  # the "camera": linear plus a curvature the local model does not know
        return q @ A + 0.3 * np.sin(q[:3]) * 10

    q0 = np.zeros(7)
    J = A + np.diag([3.0, 3.0, 3.0, 0, 0, 0, 0])[:, :3]  # the true Jacobian at q0
    goal = seen(q0) + np.array([6.0, -4.0, 3.0])
    once = jac.jacobian_target(q0, goal - seen(q0), J)
    assert np.linalg.norm(seen(once) - goal) > 0.5
    q = q0
    for _ in range(30):
        q = jac.servo_step(q, seen(q), goal, J, gain=0.5, cap=1.0)
    assert np.linalg.norm(seen(q) - goal) < 0.05


def test_servo_step_is_capped_and_clipped():
    J = np.eye(7)[:, :3]
    far = np.array([10.0, 0, 0])
    q = jac.servo_step(np.zeros(7), np.zeros(3), far, J, gain=1.0, cap=0.2)
    assert np.linalg.norm(q) == pytest.approx(0.2) and q[0] == pytest.approx(0.2)
    q = jac.servo_step(np.zeros(7), np.zeros(3), far, J, 1.0, 5.0, None, np.ones(7))
    assert q[0] == 1.0
    # ``reach``: the step aims at most that far along the way to the goal (closed-loop's
    # descent), and a goal nearer than that is aimed at whole.
    short = jac.servo_step(np.zeros(7), np.zeros(3), far, J, 0.8, 5.0, reach=4.0)
    assert short[:3] == pytest.approx([0.8 * 4.0, 0.0, 0.0])
    near = np.array([0.0, 3.0, 0.0])
    assert jac.servo_step(np.zeros(7), np.zeros(3), near, J, 0.8, 5.0, reach=4.0)[:3] == (
        pytest.approx([0.0, 2.4, 0.0])
    )


def test_the_retreat_goes_back_until_the_hand_is_seen_clear_of_the_target():
    from pps_drake.agent.grasp import retreat_index

    target = np.array([50.0, 50.0])
    path = np.array([[10.0, 10.0], [30.0, 40.0], [45.0, 47.0], [48.0, 52.0]])  # ends at n_p
    assert retreat_index(path, target, min_px=12) == 1  # n_p and the node before are too near
    assert retreat_index(path, target, min_px=2) == 3  # n_p itself is clear
    assert retreat_index(path[2:], target, min_px=12) == 0  # none is: back to the start
    unseen = path.copy()
    unseen[2] = np.nan
    assert retreat_index(unseen, target, min_px=12) == 2  # a hand out of view is clear of it


def test_the_planners_eq4_brings_the_fingers_ends_onto_the_target():
    """GraspPlanner's eq.-4 move for a hand whose image is linear in q: the fingers' ends
    c + v land on c_t, where the hand's centre c (the paper's point) stays a finger vector
    short of it."""
    from pps_drake.agent.grasp_planner import GraspPlanner
    from pps_drake.graph.pps_graph import CameraPercepts, PpsGraph

    rng = np.random.default_rng(7)
    n = 40
    q = rng.uniform(-0.5, 0.5, size=(n, 7))
    A = rng.normal(scale=20.0, size=(7, 3)) * [1.0, 1.0, 0.01]  # pixels and metres per rad
    B = rng.normal(scale=2.0, size=(7, 3)) * [1.0, 1.0, 0.01]
    centres = q @ A + [80.0, 60.0, 1.2]
    fingers = q @ B + [0.0, 6.0, 0.02]
    shape = (n, 4, 4)
    percepts = CameraPercepts(
        rgb=np.zeros((*shape, 3), np.uint8),
        gripper=np.ones(shape, bool),
        robot=np.ones(shape, bool),
        swept=None,
        depth=np.ones(shape, np.float32),
        hand_centre=centres,
        finger=fingers,
    )
    edges = np.array([(i, j) for i in range(n) for j in range(n) if i != j])
    graph = PpsGraph(q=q, edges=edges, cameras={"camera0": percepts}, info=None)
    planner = GraspPlanner(graph, "camera0")
    c_t = (q[0] + 0.05) @ (A + B) + [80.0, 66.0, 1.22]  # the ends' image near n_p's
    q_final, node = planner._jacobian_final(0, c_t)
    assert node == 0  # n_p has a local model of its own
    k = planner.k
    ends = g.scaled(q_final @ (A + B) + [80.0, 6.0 + 60.0, 1.22], k)
    np.testing.assert_allclose(ends, g.scaled(c_t, k), atol=1e-6)
    centre = g.scaled(q_final @ A + [80.0, 60.0, 1.2], k)
    assert np.linalg.norm(centre - g.scaled(c_t, k)) > 1.0


def test_halfway_down_lowers_a_top_along_the_fingers_to_the_middle():
    """``halfway_down``: from a top 6 cm in front of a floor facing the camera (1/d = 1/1.5),
    along the fingers pointing away from the camera, the middle lies 3 cm in; the path is
    followed in scaled (u, v, d) whatever the fingers' slant; fingers pointing back towards
    the camera never reach the floor."""
    floor = np.array([0.0, 0.0, 1 / 1.5])
    top = np.array([80.0, 60.0, 1.44])
    middle = g.halfway_down(top, np.array([0.0, 0.0, 1.0]), floor, k=100.0)
    assert middle == pytest.approx([80.0, 60.0, 1.47], abs=1e-3)
    slanted = g.halfway_down(top, np.array([3.0, 0.0, 4.0]), floor, k=100.0)
    assert slanted == pytest.approx([80.0 + 4.5 / 2, 60.0, 1.47], abs=0.05)  # 6 px in: 4.5 across
    assert g.halfway_down(top, np.array([0.0, 0.0, -1.0]), floor, k=100.0) is None


def test_halfway_down_meets_a_tilted_surface_where_the_fingers_line_does():
    """On a surface tilted across the image (its depth changing with u), the fingers' line
    meets it where the surface's depth under the line, not under the top, equals the line's:
    found here by bisection, independently of ``halfway_down``'s steps."""
    k, top = 100.0, np.array([80.0, 60.0, 1.30])
    surface = np.array([1e-3, 0.0, 1 / 1.5 - 0.08])  # 1/d = a u + c: nearer at larger u
    down = np.array([3.0, 0.0, 4.0]) / 5.0
    start = g.scaled(top, k)

    def gap(step):  # the surface's scaled depth under the line, less the line's
        u, v, d = start + step * down
        return k / (surface @ [u, v, 1.0]) - d

    low, high = 0.0, 60.0
    for _ in range(60):
        low, high = (
            (low, (low + high) / 2) if gap((low + high) / 2) <= 0 else ((low + high) / 2, high)
        )
    meet = start + high * down
    expected = (start + meet) / 2
    expected[2] /= k
    assert g.halfway_down(top, down, surface, k) == pytest.approx(expected, abs=0.05)
    under_top = k / (surface @ [top[0], top[1], 1.0])  # the surface beneath the top itself
    assert abs(meet[2] - under_top) > 1.0  # a line read under the top would land elsewhere
