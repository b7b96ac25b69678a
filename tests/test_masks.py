"""Perception primitives on synthetic images (reach paper eqs. 1, 2, 8; grasp paper §II.A)."""

import numpy as np
import pytest

from pps_drake.perception.masks import (
    background_depth,
    colour_mask,
    connected_components,
    depth_range,
    foreground_objects,
    hand_centre,
    iou,
    match_objects,
    surface_fit,
    surface_gap,
    swept_hull,
    swept_union,
    top_centre,
)

H, W = 120, 160


def box(r0, r1, c0, c1):
    mask = np.zeros((H, W), bool)
    mask[r0:r1, c0:c1] = True
    return mask


def test_iou_values_and_empty_rule():
    a = box(0, 10, 0, 10)
    assert iou(a, a) == 1.0
    assert iou(a, box(0, 10, 5, 15)) == pytest.approx(50 / 150)
    assert iou(a, box(50, 60, 50, 60)) == 0.0
    assert iou(a, np.zeros_like(a)) == 0.0  # one empty: total change
    assert iou(np.zeros_like(a), np.zeros_like(a)) is None  # both empty: undefined (eq. 8)


def _scene(rng, objects, noise=6.0):
    """A grey background with coloured rectangles, plus Gaussian pixel noise."""
    image = np.full((H, W, 3), 120.0)
    for (r0, r1, c0, c1), colour in objects:
        image[r0:r1, c0:c1] = colour
    image += rng.normal(0, noise, image.shape)
    return np.clip(image, 0, 255).astype(np.uint8)


def test_foreground_objects_found_despite_noise_largest_first():
    rng = np.random.default_rng(1)
    reference = _scene(rng, [])
    image = _scene(rng, [((20, 50, 30, 60), (230, 200, 20)), ((70, 80, 100, 112), (20, 160, 40))])
    found = foreground_objects(image, reference, threshold=40.0, min_area=20)
    assert len(found) == 2
    assert iou(found[0], box(20, 50, 30, 60)) > 0.9
    assert iou(found[1], box(70, 80, 100, 112)) > 0.85
    # Noise alone is no foreground object.
    assert foreground_objects(_scene(rng, []), reference, threshold=40.0, min_area=20) == []


def test_connected_components_drop_small_ones():
    mask = box(0, 10, 0, 10) | box(50, 52, 50, 52)
    assert len(connected_components(mask, min_area=1)) == 2
    assert len(connected_components(mask, min_area=5)) == 1


def test_match_objects_follows_objects_that_moved_a_little():
    before = [box(10, 30, 10, 30), box(60, 80, 100, 120)]
    after = [box(62, 82, 102, 122), box(12, 32, 10, 30), box(100, 110, 0, 10)]
    assert match_objects(before, after) == {0: 1, 1: 0}
    assert match_objects(before, []) == {}


def test_swept_hull_contains_both_endpoints_and_the_gap_between():
    g_i, g_j = box(10, 20, 10, 20), box(10, 20, 80, 90)
    hull = swept_hull(g_i, g_j)
    assert np.all(hull[g_i]) and np.all(hull[g_j])
    assert hull[15, 50]  # between the two endpoint masks
    assert not hull[60, 50]
    assert np.array_equal(swept_union([g_i, g_j]), g_i | g_j)


def test_colour_mask_picks_the_magenta_marker():
    image = np.full((H, W, 3), 120, np.uint8)
    image[5:15, 5:25] = (255, 0, 255)
    image[40:50, 40:50] = (220, 30, 30)  # red is not magenta
    mask = colour_mask(image, (140, 120, 80), (165, 255, 255))
    assert np.array_equal(mask, box(5, 15, 5, 25))


def test_depth_range_and_hand_centre_ignore_invalid_depth():
    depth = np.full((H, W, 1), 2.0, np.float32)
    depth[10:20, 30:50, 0] = np.linspace(0.9, 1.1, 20)
    depth[10, 30, 0] = np.inf
    depth[11, 30, 0] = 0.0
    gripper = box(10, 20, 30, 50)
    low, high = depth_range(depth, gripper)
    assert low == pytest.approx(0.9)  # the 0.0 (no return) was not counted
    assert high == pytest.approx(1.1)  # nor the inf
    u, v, d = hand_centre(gripper, depth)
    assert (u, v) == pytest.approx((39.5, 14.5))
    assert 0.95 < d < 1.05
    assert depth_range(depth, np.zeros((H, W), bool)) is None
    assert hand_centre(np.zeros((H, W), bool), depth) is None


def test_finger_direction_points_from_wrist_to_tips():
    from pps_drake.perception.masks import finger_direction

    gripper = box(50, 60, 60, 100)  # a horizontal bar, 40 px long
    arm = box(45, 65, 30, 60)  # the arm attached on its left
    direction = finger_direction(gripper, arm | gripper)
    assert direction == pytest.approx([1.0, 0.0], abs=1e-6)
    arm_right = box(45, 65, 100, 130)
    assert finger_direction(gripper, arm_right | gripper) == pytest.approx([-1.0, 0.0], abs=1e-6)
    vertical = box(20, 60, 70, 76)
    above = box(5, 20, 65, 81)
    assert finger_direction(vertical, above | vertical) == pytest.approx([0.0, 1.0], abs=1e-6)
    assert finger_direction(gripper, gripper) is None  # nothing to tell the wrist by


def test_a_hand_seen_off_the_graph_takes_its_fingers_sense_from_a_hint():
    from pps_drake.perception.masks import finger_vector, seen_finger_vector

    gripper = box(50, 60, 60, 100)  # a horizontal bar, 40 px long
    arm = box(45, 65, 30, 60)  # the arm attached on its left
    depth = np.full((H, W), 1.0)
    depth[:, 80:] = 0.9  # the tip half nearer the camera
    stored = finger_vector(gripper, arm | gripper, depth)
    assert stored[0] > 0 and stored[2] == pytest.approx(-0.1)
    # No arm segment to tell the wrist by: the sense of a stored finger vector decides.
    assert seen_finger_vector(gripper, depth, stored) == pytest.approx(stored)
    assert seen_finger_vector(gripper, depth, -stored) == pytest.approx(-stored)
    assert seen_finger_vector(gripper, depth, np.full(3, np.nan)) is None


def test_tracking_follows_a_small_object_past_larger_specks():
    from pps_drake.agent.perception import track

    cube = box(50, 56, 50, 56)  # 36 px
    speck = box(10, 12, 0, 40)  # 80 px of arm-edge flicker, larger than the cube
    moved_cube = box(80, 86, 100, 106)
    (views,) = track([{"c": cube}], {"c": [speck, cube]}, (H, W))
    assert np.array_equal(views["c"], cube)  # matched by overlap, not by size
    # An object that overlaps nothing any more takes the largest leftover component.
    (views,) = track([{"c": cube}], {"c": [moved_cube]}, (H, W))
    assert np.array_equal(views["c"], moved_cube)
    # Two objects keep their identities when one of them moves.
    other = box(20, 30, 120, 130)
    target, obstacle = track([{"c": cube}, {"c": other}], {"c": [other, moved_cube]}, (H, W))
    assert np.array_equal(obstacle["c"], other) and np.array_equal(target["c"], moved_cube)


def test_tracking_splits_a_component_that_merges_two_objects():
    from pps_drake.agent.perception import track

    obstacle = box(40, 70, 60, 80)
    target = box(50, 60, 100, 110)
    fallen = box(55, 65, 80, 100)  # the target knocked against the obstacle: one component
    target_view, obstacle_view = track(
        [{"c": target}, {"c": obstacle}], {"c": [obstacle | fallen]}, (H, W)
    )
    # Each pixel goes to the nearer last silhouette: the obstacle, which stayed put, keeps
    # its own and the near half of the fallen target (columns 80-89).
    assert np.array_equal(obstacle_view["c"], obstacle | box(55, 65, 80, 90))
    assert np.array_equal(target_view["c"], box(55, 65, 90, 100))
    # A component over two silhouettes is split between them as well.
    target_view, obstacle_view = track(
        [{"c": target}, {"c": obstacle}], {"c": [obstacle | box(50, 60, 80, 110)]}, (H, W)
    )
    assert np.array_equal(obstacle_view["c"], obstacle | box(50, 60, 80, 90))
    assert np.array_equal(target_view["c"], box(50, 60, 90, 110))


def test_tracking_tells_a_new_object_from_the_one_it_stands_against():
    from pps_drake.agent.perception import track

    target = box(50, 56, 50, 56)  # seen alone first
    obstacle = box(40, 60, 57, 70)  # placed against it: one component in this camera
    target_view, obstacle_view = track([{"c": target}, {}], {"c": [target | obstacle]}, (H, W))
    # The obstacle's column next to the target stays with the target (a pixel's margin).
    assert np.array_equal(target_view["c"], target | box(49, 57, 56, 57) & obstacle)
    assert np.array_equal(obstacle_view["c"], obstacle & ~box(49, 57, 56, 57))


def test_tracking_leaves_an_object_unseen_unless_it_may_appear():
    from pps_drake.agent.perception import track

    cube = box(50, 56, 50, 56)
    speck = box(10, 12, 0, 20)  # arm-edge flicker
    unseen = {"c": np.zeros((H, W), bool)}
    (views,) = track([unseen], {"c": [speck]}, (H, W), appear=False)
    assert not views["c"].any()
    (views,) = track([unseen], {"c": [cube]}, (H, W))  # e.g. no longer hidden by the arm
    assert np.array_equal(views["c"], cube)
    # A lost object (it moved) still takes what is left over.
    (views,) = track([{"c": cube}], {"c": [speck]}, (H, W), appear=False)
    assert np.array_equal(views["c"], speck)


def test_depth_is_read_off_silhouette_edges():
    from pps_drake.perception.masks import without_depth_edges

    depth = np.full((H, W), 2.0, np.float32)
    depth[10:20, 30:50] = np.linspace(0.9, 0.91, 20)  # a gripper, gently sloped
    depth[0, 0] = 0.0
    clean = without_depth_edges(depth[..., None])
    assert np.isnan(clean[0, 0])  # no return stays none
    assert np.isnan(clean[9, 40]) and np.isnan(clean[20, 40])  # the background beside it
    assert clean[10, 40] == pytest.approx(depth[10, 40])  # its own border pixels: kept
    assert clean[5, 5] == pytest.approx(2.0)
    gripper = box(9, 21, 29, 51)  # a segment one pixel too wide all round
    assert depth_range(depth, gripper)[1] == pytest.approx(2.0)  # the raw range reaches behind
    assert depth_range(clean, gripper)[1] < 0.92
    stacked = without_depth_edges(np.stack([depth, depth]))
    assert np.array_equal(np.isnan(stacked[1]), np.isnan(clean))


def test_surface_gap_is_the_depth_step_beneath_the_hand():
    # A hand 1.00 m away whose lowest row meets a table 1.05 m away under it.
    depth = np.full((40, 50), 1.05, np.float32)
    gripper = np.zeros((40, 50), bool)
    gripper[10:20, 20:30] = True
    depth[gripper] = 1.0
    background = np.full_like(depth, 1.05)
    assert surface_gap(gripper, depth, background) == pytest.approx(0.05, abs=1e-6)
    # Held high: the surface under it in the image lies 0.8 m behind it.
    far = np.where(gripper, 1.0, 1.8).astype(np.float32)
    assert surface_gap(gripper, far, np.full_like(far, 1.8)) == pytest.approx(0.8, abs=1e-6)
    # The arm under the hand is not the surface: those columns do not count, and with none
    # left, the hand is not near a surface.
    arm = depth.copy()
    arm[20:30, 20:25] = 1.01
    assert surface_gap(gripper, arm, background) == pytest.approx(0.05, abs=1e-6)
    arm[20:30, 20:30] = 1.01
    assert surface_gap(gripper, arm, background) == float("inf")
    assert surface_gap(np.zeros_like(gripper), depth, background) == float("inf")
    # The background is the farthest return over views; no return anywhere stays inf.
    views = np.stack([arm, depth, background, np.zeros_like(depth)])
    views[:, 0, 0] = 0.0
    behind = background_depth(views)
    assert np.allclose(behind.ravel()[1:], 1.05) and behind[0, 0] == np.inf


def test_persistence_is_judged_on_the_pixels_nothing_else_covers():
    from pps_drake.agent.perception import others, persistence_ious

    obstacle = box(40, 60, 60, 80)
    target = box(45, 55, 100, 110)
    pushed = box(45, 55, 66, 76)  # the target pushed in front of the obstacle
    before = [{"c": target}, {"c": obstacle}]
    after = [{"c": pushed}, {"c": obstacle & ~pushed}]  # the obstacle, partly hidden
    plain = persistence_ious(before[1], after[1])
    assert plain["c"] < 0.8  # its mask lost what the target now hides
    judged = persistence_ious(before[1], after[1], others(before, 1, after))
    assert judged["c"] == pytest.approx(1.0)  # on what is left free, it stayed put
    # The target itself did move, whatever the obstacle covers.
    assert persistence_ious(before[0], after[0], others(before, 0, after))["c"] == 0.0
    # An object the others hide all but entirely is not judged in that camera.
    hidden = {"c": box(40, 60, 60, 80)}
    assert persistence_ious({"c": pushed}, {"c": pushed}, hidden)["c"] is None


def test_a_silhouettes_flickering_edge_is_not_a_change_but_a_move_is():
    from pps_drake.perception.masks import iou, tolerant_iou

    cube = box(10, 18, 10, 18)  # 64 px
    noisy = cube.copy()
    noisy[10, 10] = noisy[17, 14] = False  # two edge pixels lost to noise
    noisy[18, 12] = noisy[13, 9] = True  # two gained just outside
    assert iou(cube, noisy) < 0.95  # below the 0.96-0.97 thresholds learned for small objects
    assert tolerant_iou(cube, noisy) == 1.0
    shifted = np.roll(cube, 3, axis=1)  # moved 3 px
    assert tolerant_iou(cube, shifted) < 0.8
    assert tolerant_iou(cube, np.zeros_like(cube)) == 0.0
    assert tolerant_iou(np.zeros_like(cube), np.zeros_like(cube)) is None


def test_a_merged_component_is_split_by_the_objects_colours_and_grey_by_nearness():
    """A blue target pushed against a red block that stayed put: one component. By nearness
    alone the target's pixels beside the block go to the block; by colour each keeps its
    own, and pixels of neither colour (the arm's grey edge) still go by nearness."""
    from pps_drake.agent.perception import split_merged
    from pps_drake.perception.masks import colour_of

    image = np.full((20, 30, 3), 90, np.uint8)  # grey table
    red, blue = np.zeros((20, 30), bool), np.zeros((20, 30), bool)
    red[5:15, 4:12] = True  # the block, where it stood and stands
    blue[5:15, 12:20] = True  # the target, now against it
    grey = np.zeros((20, 30), bool)
    grey[5:15, 20:23] = True  # the arm's edge, changed from the stored image
    image[red] = (200, 30, 30)
    image[blue] = (30, 40, 200)
    before_red = red.copy()
    before_blue = np.zeros_like(red)
    before_blue[5:15, 22:29] = True  # the target's silhouette before it was pushed
    component = red | blue | grey
    colours = [colour_of(image, before_red), colour_of(image, blue)]
    by_nearness = split_merged(component, [before_red, before_blue], [])
    by_colour = split_merged(component, [before_red, before_blue], [], image, colours)
    block = max(by_nearness, key=lambda p: (p & before_red).sum())
    assert (block & blue).sum() > 0  # nearness gives the block some of the target
    block = max(by_colour, key=lambda p: (p & before_red).sum())
    target = next(p for p in by_colour if p is not block)
    assert np.array_equal(block, red) and np.array_equal(target & blue, blue)
    assert np.array_equal(target & grey, grey)  # nearer the target's silhouette
    # Objects of one colour cannot be told apart by it: nearness decides, as without colours.
    same = split_merged(component, [before_red, before_blue], [], image, [colours[0]] * 2)
    assert len(same) == len(by_nearness)
    assert all(np.array_equal(a, b) for a, b in zip(same, by_nearness, strict=True))


def test_the_third_move_is_judged_where_the_arm_left_the_object_free_at_both_nodes():
    from pps_drake.agent.perception import third_move_ious

    block = box(40, 60, 60, 80)
    arm_at_ni = box(0, 50, 50, 70)  # the arm hides the block's top left at n_i
    arm_at_nj = box(0, 45, 70, 90)  # and its top right at n_j
    covered = {"c": arm_at_ni | arm_at_nj}
    far = {"c": box(0, 20, 0, 20)}  # the arm at n_j, grown, well away from the block
    at_o2 = {"c": block & ~arm_at_ni}
    # It stayed put: the pixels seen at both looks agree, whatever the arm hides at n_j.
    assert third_move_ious(at_o2, {"c": block & ~arm_at_nj}, covered, far)["c"] == 1.0
    # Knocked along by the third move: its free pixels changed.
    moved = box(40, 60, 75, 95)
    assert third_move_ious(at_o2, {"c": moved & ~arm_at_nj}, covered, far)["c"] < 0.5
    # Hidden at n_i and seen at n_j is no change: that camera is not judged.
    hidden = {"c": np.zeros((H, W), bool)}
    assert third_move_ious(hidden, {"c": block}, covered, far)["c"] is None
    # Nor where the arm at n_j stands against it.
    against = {"c": arm_at_nj}
    assert third_move_ious(at_o2, {"c": moved & ~arm_at_nj}, covered, against)["c"] is None


def test_a_boxs_top_is_found_above_the_surface_it_stands_on():
    """``surface_fit`` recovers a plane seen through a pinhole (1/d linear in u, v) from a
    ring round an object, and ``top_centre`` takes the object's highest pixels, not the
    mean of all it shows: a box whose near face shows pulls the mean of its pixels towards
    the camera, and its top's centre stays where the top is."""
    v, u = np.mgrid[0:H, 0:W].astype(float)
    coef = np.array([2e-4, 4e-3, 0.3])  # 1/d: the floor recedes up the image
    depth = (1.0 / (coef[0] * u + coef[1] * v + coef[2])).astype(np.float32)
    top, face = box(50, 60, 70, 90), box(60, 66, 70, 90)  # the top, then the near face
    depth[top] -= 0.08  # the top stands 8 cm nearer than the floor behind it
    depth[60:66, 70:90] -= np.linspace(0.06, 0.01, 6)[:, None].astype(np.float32)
    mask = top | face
    fit = surface_fit(mask, depth)
    assert fit is not None and np.allclose(fit, coef, rtol=1e-3)
    centre = top_centre(mask, depth, fit)
    assert centre is not None and np.allclose(centre[:2], [79.5, 54.5])
    assert hand_centre(mask, depth)[1] > 56.5  # the mean leans towards the near face
    assert surface_fit(mask, np.zeros_like(depth)) is None  # no valid depth round it
    assert top_centre(mask, np.zeros_like(depth), fit) is None
