"""Learning and planning on synthetic data (reach paper eqs. 8–15)."""

import math

import networkx as nx
import numpy as np
import pytest

from pps_drake.graph.percepts import MOMENTS, moment_codes
from pps_drake.learning.bump_table import BumpTable
from pps_drake.learning.events import (
    CLIP_SIGMA,
    camera_thresholds,
    equal_z_threshold,
    is_bump,
    persistent_change,
    sigma_clipped,
    two_clusters,
)
from pps_drake.learning.features import (
    ARM_CONTACT,
    SYNCHRONOUS,
    SYNCHRONOUS_COVER,
    arm_contact,
    d_features,
    d_vector,
    edge_features,
    features_without,
    intersection_features,
    synchronous_cover,
)
from pps_drake.learning.naive_bayes import (
    GaussianNaiveBayes,
    cross_validated_accuracy,
    fit_temperature,
    held_out_log_ratios,
)
from pps_drake.planning.reach import (
    best_trajectory,
    candidate_final_edges,
    p_avoid,
    p_both,
    p_full,
    shortest_reach,
)


def test_equal_z_threshold_on_bimodal_data():
    rng = np.random.default_rng(0)
    rare = rng.normal(0.3, 0.1, 15)
    common = rng.normal(0.95, 0.02, 200)
    a, low, high = equal_z_threshold(np.concatenate([common, rare]))
    assert low.count == 15 and high.count == 200
    # Equal |z| on both sides, by construction of the rule.
    assert (a - low.mean) / low.std == pytest.approx((high.mean - a) / high.std)
    assert low.mean < a < high.mean
    # Closer to the tight common cluster than the midpoint would be.
    assert a > (low.mean + high.mean) / 2
    # Hand computation on a tiny set: low {0.2, 0.4} (σ 0.1), high {0.9, 1.0} (σ 0.05).
    a, _, _ = equal_z_threshold(np.array([0.2, 0.4, 0.9, 1.0]))
    assert a == pytest.approx((0.3 * 0.05 + 0.95 * 0.1) / 0.15)


def test_a_small_push_among_still_objects_is_not_their_noise():
    """2-means puts IOUs of small pushes (0.8, 0.85) in the common cluster of still objects
    (0.99 and over), and the threshold falls half way to the knocked-over objects' near 0;
    sigma-clipped, the common cluster is the still objects alone, and the threshold lies
    just below them (camera0 at development seed 4, learning.events.CLIP_SIGMA)."""
    still = np.r_[np.full(55, 1.0), np.full(4, 0.995)]
    values = np.r_[still, [0.0, 0.0, 0.01, 0.05, 0.08], [0.8, 0.85]]
    plain, _, common = equal_z_threshold(values)
    assert plain < 0.6 and common.count == len(still) + 2
    clipped, low, high = equal_z_threshold(values, CLIP_SIGMA)
    assert 0.9 < clipped < 0.99 and high.count == len(still) and low.count == 7
    assert sigma_clipped(np.array([0.0]), np.array([0.99, 1.0, 0.98]), 4.0)[1].size == 3


def test_threshold_needs_two_clusters():
    with pytest.raises(ValueError, match="single cluster"):
        equal_z_threshold(np.full(10, 0.97))
    low, high = two_clusters(np.array([0.1, 0.12, 0.9, 0.95, 0.97]))
    assert list(low) == [0.1, 0.12] and len(high) == 3


def test_a_camera_that_saw_no_bump_takes_the_pooled_threshold():
    rng = np.random.default_rng(3)

    def babble(rare):
        return np.concatenate([np.clip(rng.normal(0.995, 0.005, 60), 0, 1), rare])

    values = {
        "camera0": np.clip(rng.normal(0.97, 0.03, 60), 0, 1),  # saw no Bump: noise alone
        "camera1": babble(rng.normal(0.3, 0.05, 6)),
        "camera2": babble(rng.normal(0.25, 0.05, 6)),
    }
    with pytest.raises(ValueError, match="not bimodal"):
        equal_z_threshold(values["camera0"])
    thresholds, fits, reasons = camera_thresholds(values)
    assert list(reasons) == ["camera0"] and "not bimodal" in reasons["camera0"]
    assert [fits[c]["source"] for c in sorted(fits)] == ["pooled", "own", "own"]
    pooled, _, _ = equal_z_threshold(np.concatenate(list(values.values())), CLIP_SIGMA)
    assert thresholds["camera0"] == pytest.approx(pooled)
    own = equal_z_threshold(values["camera1"], CLIP_SIGMA)[0]
    assert thresholds["camera1"] == pytest.approx(own)
    # A still object's IOU in camera0 stays unchanged; a moved one is now seen there.
    assert not is_bump({"camera0": 0.99}, thresholds) and is_bump({"camera0": 0.5}, thresholds)
    # Noise alone in every camera: nothing to learn, pooled or not, and the reasons say both.
    noise = {c: np.clip(rng.normal(0.97, 0.03, 60), 0, 1) for c in ("camera0", "camera1")}
    thresholds, fits, reasons = camera_thresholds(noise)
    assert thresholds == {} and fits == {} and sorted(reasons) == ["camera0", "camera1"]
    assert all("all cameras pooled: " in why for why in reasons.values())
    # One camera separates, the pooled values do not: it keeps its own, the other has none.
    mixed = {"camera0": noise["camera0"], "camera1": babble([0.86, 0.88, 0.9])}
    with pytest.raises(ValueError):
        equal_z_threshold(np.concatenate(list(mixed.values())), CLIP_SIGMA)
    thresholds, fits, reasons = camera_thresholds(mixed)
    assert list(thresholds) == ["camera1"] and fits["camera1"]["source"] == "own"
    assert list(reasons) == ["camera0"]


def test_bump_rule_with_undefined_iou():
    thresholds = {"c1": 0.8, "c2": 0.7, "c3": 0.75}
    assert not persistent_change(None, 0.8)
    assert not is_bump({"c1": None, "c2": None, "c3": None}, thresholds)
    assert not is_bump({"c1": 0.95, "c2": 0.9, "c3": None}, thresholds)
    assert is_bump({"c1": 0.95, "c2": 0.5, "c3": None}, thresholds)


def _box(shape, r0, r1, c0, c1):
    m = np.zeros(shape, bool)
    m[r0:r1, c0:c1] = True
    return m


def test_intersection_and_d_features_on_hand_made_masks():
    shape = (40, 40)
    obj = _box(shape, 10, 20, 10, 20)  # 10 x 10
    swept = _box(shape, 10, 20, 15, 35)  # 10 x 20, overlapping a 10 x 5 strip
    d = d_features(obj, swept)
    assert d[0] == 50
    assert d[1] == pytest.approx(0.5) and d[2] == pytest.approx(0.25)
    assert d[3] == pytest.approx(50 / 250)
    # D5-D7 against a brute-force scan of square sizes.
    import cv2

    def first_empty(erode_o, erode_g):
        s = 1
        while True:
            k = np.ones((s, s), np.uint8)
            o = (
                cv2.erode(obj.astype(np.uint8), k, borderType=cv2.BORDER_CONSTANT, borderValue=0)
                if erode_o and s > 1
                else obj
            )
            g = (
                cv2.erode(swept.astype(np.uint8), k, borderType=cv2.BORDER_CONSTANT, borderValue=0)
                if erode_g and s > 1
                else swept
            )
            if not np.any(o.astype(bool) & g.astype(bool)):
                return s
            s += 1

    assert d[4] == first_empty(True, False)
    assert d[5] == first_empty(False, True)
    assert d[6] == first_empty(True, True)
    # A 5-pixel-wide overlap needs a bigger square than a 1-pixel one.
    thin = _box(shape, 10, 20, 19, 35)
    assert d_features(obj, thin)[4] < d[4]
    # Disjoint masks: no overlap, and s = 1 already separates them.
    far = _box(shape, 30, 35, 30, 35)
    assert list(d_features(obj, far)) == [0, 0, 0, 0, 1, 1, 1]
    assert intersection_features({"a": swept, "b": far}, {"a": obj, "b": obj}) == frozenset({"a"})
    assert d_vector({"a": swept, "b": far}, {"a": obj}, ["a", "b"]).shape == (14,)


def test_naive_bayes_matches_hand_computation():
    X = np.array([[0.0], [2.0], [4.0], [6.0]])
    y = np.array([False, False, True, True])
    model = GaussianNaiveBayes.fit(X, y, prior=0.25)
    # Class means 1 and 5, variances 1 and 1. At x = 3 the likelihoods are equal, so the
    # posterior is the prior.
    assert model.p_bump([[3.0]])[0] == pytest.approx(0.25)
    # At x = 5: likelihood ratio exp(-(16 - 0)/2) in favour of bump.
    ratio = math.exp(-0.5 * 16) / 1.0
    expected = 0.25 / (0.25 + 0.75 * ratio)
    assert model.p_bump([[5.0]])[0] == pytest.approx(expected)


def test_temperature_undoes_overcounted_evidence():
    # Outcomes drawn from P(Bump) = sigmoid(r) while the model reports 20 r (the same
    # evidence counted 20 times, as correlated features do): the fitted τ is about 20,
    # and for ratios that already mean what they say it stays about 1.
    rng = np.random.default_rng(3)
    r = rng.normal(0.0, 2.0, 4000)
    y = rng.random(4000) < 1.0 / (1.0 + np.exp(-r))
    half = np.full(4000, 0.5)
    assert fit_temperature(20 * r, y, half) == pytest.approx(20, rel=0.15)
    assert fit_temperature(r, y, half) == pytest.approx(1, rel=0.15)
    # The temperature divides the log-likelihood ratio of eq. 11 and survives the file.
    X = np.array([[0.0], [2.0], [4.0], [6.0]])
    model = GaussianNaiveBayes.fit(X, np.array([False, False, True, True]), prior=0.25)
    model.temperature = 16.0
    expected = 0.25 / (0.25 + 0.75 * math.exp(-0.5 * 16 / 16.0))
    assert model.p_bump([[5.0]])[0] == pytest.approx(expected)
    again = GaussianNaiveBayes.from_dict(model.to_dict())
    assert again.p_bump([[5.0]])[0] == pytest.approx(expected)


def test_held_out_ratios_do_not_see_their_own_row():
    rng = np.random.default_rng(4)
    X = rng.normal(0, 1, (40, 2))
    y = np.r_[np.zeros(20, bool), np.ones(20, bool)]  # labels unrelated to X
    held_out = held_out_log_ratios(X, y, 10, np.random.default_rng(0))
    in_sample = GaussianNaiveBayes.fit(X, y).log_ratio(X)
    # Fitted to noise, the model explains its own rows better than held-out ones.
    assert np.mean(np.where(y, in_sample, -in_sample)) > np.mean(np.where(y, held_out, -held_out))


def test_cross_validated_accuracy_of_separable_data():
    rng = np.random.default_rng(1)
    X = np.concatenate([rng.normal(0, 1, (50, 3)), rng.normal(4, 1, (50, 3))])
    y = np.r_[np.zeros(50, bool), np.ones(50, bool)]
    assert cross_validated_accuracy(X, y, 5, np.random.default_rng(0)) > 0.95
    noise = rng.normal(0, 1, (100, 3))
    assert cross_validated_accuracy(noise, y, 5, np.random.default_rng(0)) < 0.75


def test_bump_table_and_candidate_edges_fall_back():
    table = BumpTable()
    for _ in range(4):
        table.record({"c1", "c2", "c3"}, True)
    table.record({"c1"}, True)
    table.record({"c1"}, False)
    table.record(set(), False)
    assert table.p_bump_given_b({"c3", "c2", "c1"}) == 1.0
    assert table.p_bump_given_b({"c1"}) == 0.5
    assert table.p_bump_given_b({"c2"}) is None
    # Naive Bayes priors by the rule of succession: never 0 or 1 from a few moves.
    assert table.prior({"c1", "c2", "c3"}) == 5 / 6
    assert table.prior(set()) == 1 / 3
    assert table.prior({"c2"}) == (5 + 1) / (7 + 2)  # unseen: over all moves
    features = [frozenset(), frozenset({"c1"}), frozenset({"c1"}), frozenset({"c2"})]
    # No edge has all three: fall back to the next most reliable set.
    assert candidate_final_edges(features, table) == [1, 2]
    features[3] = frozenset({"c1", "c2", "c3"})
    assert candidate_final_edges(features, table) == [3]
    # A set seen once, with a Bump, does not outrank 9 Bumps in 10 moves.
    for bumped in [True] * 5 + [False]:
        table.record({"c1", "c2", "c3"}, bumped)
    table.record({"c2"}, True)
    assert table.p_bump_given_b({"c2"}) == 1.0
    assert [k for k, _ in table.ranked()][:2] == ["c1+c2+c3", "c2"]
    features[0] = frozenset({"c2"})
    assert candidate_final_edges(features, table) == [3]
    assert BumpTable.from_dict(table.to_dict()) == table


def _bar(shape, rows, cols):
    mask = np.zeros(shape, bool)
    mask[rows, cols] = True
    return mask


def test_moment_codes_keep_the_order_of_a_move():
    shape = (6, 20)
    # A gripper moving left to right in 20 frames: grouped into MOMENTS parts, in order.
    frames = [_bar(shape, slice(2, 4), slice(k, k + 1)) for k in range(20)]
    codes = moment_codes(frames)
    assert codes.dtype == np.uint16
    assert np.array_equal(codes != 0, np.logical_or.reduce(frames))
    first, last = codes[2, 0], codes[2, 19]
    assert first == 1 and last == 1 << (MOMENTS - 1)
    assert all(codes[2, k] <= codes[2, k + 1] for k in range(19))
    assert moment_codes(frames[:3])[2, 2] == 1 << 2  # fewer frames than parts: one each


def test_synchronous_cover_needs_one_moment_in_every_camera():
    shape = (6, 20)
    obj = {"a": _bar(shape, slice(2, 4), slice(8, 10)), "b": _bar(shape, slice(2, 4), slice(8, 10))}
    # Camera a sees the gripper on the object early in the move, camera b late.
    early = moment_codes([_bar(shape, slice(2, 4), slice(8, 10)), _bar(shape, 0, 0)])
    late = moment_codes([_bar(shape, 0, 0), _bar(shape, slice(2, 4), slice(8, 10))])
    assert intersection_features({"a": early != 0, "b": late != 0}, obj) == {"a", "b"}
    assert synchronous_cover({"a": early, "b": late}, obj) == 0.0
    assert synchronous_cover({"a": early, "b": early}, obj) == 1.0
    # The least covered camera counts: in b the gripper covers one column of two early on.
    half = moment_codes([_bar(shape, slice(2, 4), 8), _bar(shape, slice(2, 4), 9)])
    assert synchronous_cover({"a": early, "b": half}, obj) == 0.5
    # A camera that does not see the object does not count; none seeing it is no contact.
    unseen_b = {"a": obj["a"], "b": np.zeros(shape, bool)}
    assert synchronous_cover({"a": early, "b": late}, unseen_b) == 1.0
    assert synchronous_cover({"a": early}, {"a": np.zeros(shape, bool)}) == 0.0


def test_edge_features_add_synchronous_contact_to_b():
    shape = (6, 20)
    obj = {"a": _bar(shape, slice(2, 4), slice(8, 10)), "b": _bar(shape, slice(2, 4), slice(8, 10))}
    early = moment_codes([_bar(shape, slice(2, 4), slice(8, 10)), _bar(shape, 0, 0)])
    late = moment_codes([_bar(shape, 0, 0), _bar(shape, slice(2, 4), slice(8, 10))])
    swept = {"a": early != 0, "b": late != 0}
    assert edge_features(swept, None, obj) == {"a", "b"}
    assert edge_features(swept, {"a": early, "b": late}, obj) == {"a", "b"}
    strong = {"a", "b", SYNCHRONOUS, SYNCHRONOUS_COVER}
    assert edge_features(swept, {"a": early, "b": early}, obj) == strong
    # Contact at one moment, but over less than COVER of the object in camera b.
    wide = {"a": obj["a"], "b": _bar(shape, slice(0, 6), slice(6, 14))}  # 48 px, 4 met
    assert edge_features(swept, {"a": early, "b": early}, wide) == {"a", "b", SYNCHRONOUS}
    # With one camera in B there is nothing to synchronise.
    assert edge_features({"a": swept["a"]}, {"a": early}, {"a": obj["a"]}) == {"a"}
    # E* follows what the table has learned of the sets, synchronous contact included.
    table = BumpTable()
    table.record({"a", "b", SYNCHRONOUS}, True)
    table.record({"a", "b"}, False)
    features = [frozenset({"a", "b"}), frozenset({"a", "b", SYNCHRONOUS}), frozenset({"a"})]
    assert candidate_final_edges(features, table) == [1]
    assert candidate_final_edges(features[::2], table) == [0]


def test_a_table_projected_onto_the_features_a_graph_has():
    table = BumpTable()
    for _ in range(3):
        table.record({"a", "b", SYNCHRONOUS, SYNCHRONOUS_COVER}, True)
    table.record({"a", "b", SYNCHRONOUS}, True)
    for _ in range(4):
        table.record({"a", "b"}, False)
    table.record({"a"}, False)
    assert table.projected(features_without(moments=True, arm=True)) is table
    # A graph without moments cannot tell synchronous contact: its {a, b} is every move
    # that met the object in both cameras.
    flat = table.projected(features_without(moments=False, arm=True))
    assert flat.moves == {"a+b": 8, "a": 1} and flat.bumps == {"a+b": 4, "a": 0}
    assert flat.p_bump_given_b({"a", "b"}) == 0.5
    assert table.p_bump_given_b({"a", "b"}) == 0.0  # what it would read unprojected
    features = [frozenset({"a", "b"}), frozenset({"a"})]
    assert candidate_final_edges(features, flat) == [0]
    assert features_without(moments=True, arm=False) == {ARM_CONTACT}


def test_arm_contact_needs_one_moment_in_two_cameras_or_more():
    shape = (6, 20)
    obj = {"a": _bar(shape, slice(2, 4), slice(8, 10)), "b": _bar(shape, slice(2, 4), slice(8, 10))}
    # The forearm crosses the object early in camera a and late in camera b: above or
    # behind it, no contact; crossing it early in both is.
    early = moment_codes([_bar(shape, slice(0, 6), slice(9, 12)), _bar(shape, 0, 0)])
    late = moment_codes([_bar(shape, 0, 0), _bar(shape, slice(0, 6), slice(9, 12))])
    assert not arm_contact({"a": early, "b": late}, obj)
    assert arm_contact({"a": early, "b": early}, obj)
    # Seen in one camera only there is nothing to synchronise.
    assert not arm_contact({"a": early, "b": early}, {"a": obj["a"], "b": np.zeros(shape, bool)})
    # The gripper misses the object (B = {}) while the arm meets it: the set says so.
    nowhere = {c: np.zeros(shape, bool) for c in obj}
    codes = {c: np.zeros(shape, np.uint16) for c in obj}
    assert edge_features(nowhere, codes, obj, {"a": early, "b": early}) == {ARM_CONTACT}
    assert edge_features(nowhere, codes, obj, {"a": early, "b": late}) == frozenset()
    # ... beside B's cameras, synchronous contact judged from the cameras alone.
    swept = {"a": obj["a"], "b": obj["b"]}
    gripper = {c: moment_codes([obj[c], _bar(shape, 0, 0)]) for c in obj}
    assert edge_features(swept, gripper, obj, {"a": early, "b": early}) == {
        "a",
        "b",
        SYNCHRONOUS,
        SYNCHRONOUS_COVER,
        ARM_CONTACT,
    }


def _toy():
    # 0 -> 1 -> 2 and 0 -> 3 -> 2, plus 2 -> 4 (a candidate) and 3 -> 4.
    edges = np.array([[0, 1], [1, 2], [0, 3], [3, 2], [2, 4], [3, 4]])
    graph = nx.DiGraph()
    graph.add_edges_from((int(i), int(j), {"e": e}) for e, (i, j) in enumerate(edges))
    return graph, edges


def test_shortest_reach_and_eqs_12_to_15_on_a_toy_graph():
    graph, edges = _toy()
    assert shortest_reach(graph, 0, [4], edges) == [0, 1, 4] or shortest_reach(
        graph, 0, [4], edges
    ) == [2, 3, 4]
    assert shortest_reach(graph, 0, [4, 5], edges) == [2, 5]
    p_target = np.array([0.1, 0.0, 0.0, 0.0, 0.9, 0.6])
    p_obstacle = np.array([0.0, 0.0, 0.5, 0.0, 0.0, 0.0])
    t = [0, 1, 4]
    assert p_full(t, p_target.__getitem__) == pytest.approx(0.9 * 0.9 * 1.0)
    assert p_avoid(t, [p_obstacle.__getitem__]) == pytest.approx(1.0)
    assert p_both([2, 5], p_target.__getitem__, [p_obstacle.__getitem__]) == pytest.approx(
        0.6 * 0.5
    )
    best, p = best_trajectory(graph, 0, [4, 5], edges, p_target, [p_obstacle])
    # Candidates: [0,1,4] 0.81, [2,3,4] 0.9*0.5 = 0.45, [2,5] 0.6*0.5 = 0.3.
    assert best == [0, 1, 4] and p == pytest.approx(0.81)
    best, p = best_trajectory(graph, 0, [4, 5], edges, p_target, [])
    assert best == [2, 3, 4] and p == pytest.approx(0.9)


def test_best_trajectory_breaks_near_ties_by_preference():
    graph, edges = _toy()
    p_target = np.array([0.0, 0.0, 0.0, 0.0, 0.99, 0.95])
    # [0, 1, 4] scores 0.99, [2, 5] 0.95: within a factor 0.9, so the preferred final
    # edge wins; without a preference, or beyond the tolerance, eq. 15's maximum does.
    assert best_trajectory(graph, 0, [4, 5], edges, p_target)[0] == [0, 1, 4]
    best, p = best_trajectory(graph, 0, [4, 5], edges, p_target, preference={4: 0.3, 5: 0.6})
    assert best == [2, 5] and p == pytest.approx(0.95)
    p_obstacle = np.array([0.0, 0.0, 0.2, 0.0, 0.0, 0.0])  # [2, 5] now 0.76 < 0.9 * 0.99
    best, _ = best_trajectory(
        graph, 0, [4, 5], edges, p_target, [p_obstacle], preference={4: 0.3, 5: 0.6}
    )
    assert best == [0, 1, 4]


def test_noise_alone_gives_no_threshold():
    rng = np.random.default_rng(2)
    with pytest.raises(ValueError, match="not bimodal"):
        equal_z_threshold(np.clip(rng.normal(0.97, 0.03, 100), 0, 1))
