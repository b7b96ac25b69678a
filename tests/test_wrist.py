"""The wrist (ours, beyond the grasp paper: its third condition, §V.A): the angles across
the fingers, the sweep's model of the opening, the learned offset, on hand-made arrays; then
the sweep on real renders of the hand turning about its fingers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import gripper_down_at, robot_plant
from pydrake.math import RigidTransform, RotationMatrix

from pps_drake.agent.looks import TargetView
from pps_drake.perception.masks import (
    gripper_segment,
    opening_vector,
    seen_finger_vector,
    without_depth_edges,
)
from pps_drake.planning import wrist as w
from pps_drake.planning.grasp import scaled
from pps_drake.workcell.experimenter import FINGERTIP_FRAME
from pps_drake.workcell.scenario import LoadScenario
from pps_drake.workcell.workcell import (
    ROBOT,
    FixDefaultCommands,
    GetPlant,
    MakeWorkcell,
    finger_positions,
)

DOWN = np.array([0.1, 0.8, 0.6])  # fingers seen pointing down the image and away


def test_the_plane_across_the_fingers():
    e1, e2 = w.cross_basis(DOWN)
    f = DOWN / np.linalg.norm(DOWN)
    assert np.allclose([e1 @ e1, e2 @ e2, e1 @ e2, e1 @ f, e2 @ f], [1, 1, 0, 0, 0], atol=1e-12)
    assert e1[0] > 0.9  # the image's u axis, as seen across the fingers
    assert w.cross_angle(e1, DOWN) == pytest.approx(0.0)
    assert w.cross_angle(-e1, DOWN) == pytest.approx(0.0, abs=1e-12) or math.isclose(
        w.cross_angle(-e1, DOWN), math.pi
    )
    assert w.cross_angle(e2 + 5 * f, DOWN) == pytest.approx(math.pi / 2)  # along v: no part
    assert w.cross_angle(e1 - e2, DOWN) == pytest.approx(3 * math.pi / 4)
    with pytest.raises(ValueError, match="no direction"):
        w.cross_basis(np.zeros(3))
    with pytest.raises(ValueError, match="u axis"):
        w.cross_basis(np.array([2.0, 0, 0]))


def test_off_square_is_the_gap_from_a_right_angle_between_lines():
    assert w.off_square(np.pi / 2, 0.0) == pytest.approx(0.0)
    assert w.off_square(0.0, 0.0) == pytest.approx(np.pi / 2)  # along the axis
    assert w.off_square(np.radians(100), np.radians(10)) == pytest.approx(0.0)
    # Lines, not directions: a half turn is the same line; the gap is never over 90°.
    assert w.off_square(np.radians(30) + np.pi, 0.0) == pytest.approx(np.radians(60))
    assert w.off_square(np.radians(120), 0.0) == pytest.approx(np.radians(30))
    assert w.off_square(np.radians(60), 0.0) == pytest.approx(np.radians(30))


def test_target_axis_of_a_rectangle_across_the_fingers():
    e1, e2 = w.cross_basis(DOWN)
    f = DOWN / np.linalg.norm(DOWN)
    rng = np.random.default_rng(0)
    for angle in (0.2, 1.3, 2.9):
        a, b = np.cos(angle) * e1 + np.sin(angle) * e2, -np.sin(angle) * e1 + np.cos(angle) * e2
        s, t, h = rng.uniform(-1, 1, (3, 400))
        points = 7.5 * s[:, None] * a + 4.5 * t[:, None] * b + 6 * h[:, None] * f  # its height
        found, elongation = w.target_axis(points + [80, 60, 95], DOWN)
        assert abs(np.angle(np.exp(2j * (found - angle)))) / 2 < 0.05
        assert elongation == pytest.approx((7.5 / 4.5) ** 2, rel=0.2)
    assert w.target_axis(np.array([[0, 0, 0], [1, 1, np.nan]]), DOWN) is None


def test_the_sweep_model_finds_sense_and_phase_through_noise_and_overlapping_fingers():
    rng = np.random.default_rng(1)
    turns = np.radians(np.arange(0, 180, 30))
    for sense, phase in ((1, 0.4), (-1, 2.8)):
        angles = np.mod(sense * turns + phase + rng.normal(0, 0.08, len(turns)), np.pi)
        weights = np.full(len(turns), 10.0)
        angles[2], weights[2] = np.mod(phase + 1.5, np.pi), 1.0  # fingers overlap: a short line
        model = w.fit_wrist_sweep(turns, angles, weights)
        assert model.sense == sense
        assert abs(np.angle(np.exp(2j * (model.phase - phase)))) / 2 < 0.1
        assert model.strength > 0.8
        wanted = 1.0
        assert model.angle(model.turn_for(wanted)) == pytest.approx(wanted)
        assert 0 <= model.turn_for(wanted) < np.pi
    with pytest.raises(ValueError, match="2 usable looks"):
        w.fit_wrist_sweep([0, 1, 2], [0.1, 0.2, np.nan], [1, 1, 0])


def test_the_preferred_offset_is_where_grasps_were_most_often():
    rng = np.random.default_rng(3)
    tried = rng.uniform(0, np.pi, 400)
    # Grasps most often near 10° (across the wrap from 170°), a few anywhere.
    near = np.abs(np.angle(np.exp(2j * (tried - np.radians(10))))) / 2 < np.radians(12)
    grasped = near & (rng.uniform(size=400) < 0.7) | (rng.uniform(size=400) < 0.05)
    offset, rate, n = w.preferred_offset(tried, grasped)
    assert n == grasped.sum()
    assert abs(np.degrees(np.angle(np.exp(2j * (offset - np.radians(10))))) / 2) < 6
    assert 0.3 < rate < 0.9  # smoothed: below the 0.7 within the peak
    # Trials that grasped only because they were tried often do not make the preference.
    crowded = np.r_[np.full(50, 1.0), np.full(4, 2.0)]
    won = np.r_[np.arange(50) < 10, np.ones(4, bool)]
    assert w.preferred_offset(crowded, won)[0] == pytest.approx(2.0, abs=np.radians(8))
    assert w.preferred_offset(np.r_[crowded, np.nan], np.r_[won, True])[2] == 14
    with pytest.raises(ValueError, match="no grasp"):
        w.preferred_offset(tried, np.zeros(400, bool))
    with pytest.raises(ValueError, match="no grasp"):
        w.preferred_offset([np.nan], [True])


def test_a_placement_counts_once_however_many_offsets_grasped_it():
    offsets = np.radians(np.arange(0, 180, 15))
    tried = np.tile(offsets, 4)  # four placements, each at every offset
    placement = np.repeat(np.arange(4), len(offsets))
    # Placement 0 grasps wherever the wrist is turned; the three others only near 90°.
    grasped = (placement == 0) | (np.abs(tried - np.pi / 2) < np.radians(8))
    offset, _, n = w.preferred_offset(tried, grasped, placement)
    assert n == len(offsets) + 3
    assert offset == pytest.approx(np.pi / 2, abs=np.radians(5))
    # Placement 0's twelve grasps, counted one by one, outweigh the three at 90° in the
    # rate's pseudo-trial and flatten it; counted once, the peak stands out.
    flat = w.preferred_offset(tried, grasped)[1]
    peaked = w.preferred_offset(tried, grasped, placement)[1]
    assert peaked > flat
    # A placement tried at one offset only weighs as much as one tried at all twelve.
    alone = w.preferred_offset(np.r_[offsets, 0.3], np.r_[np.zeros(12, bool), True], [0] * 12 + [1])
    assert alone[0] == pytest.approx(0.3, abs=np.radians(3))


def test_the_wrist_joint_and_its_target_value():
    rng = np.random.default_rng(2)
    jacobians = [rng.normal(0, 50, (7, 3)) for _ in range(9)]
    for J in jacobians:
        J[4] *= 0.05
    assert w.wrist_joint(jacobians) == 4
    with pytest.raises(ValueError):
        w.wrist_joint([])
    assert w.wrist_target(0.5, 0.0, -3.0, 3.0) == pytest.approx(0.5)
    assert w.wrist_target(0.5, 2.5, -3.0, 3.7) == pytest.approx(0.5 + np.pi)
    assert w.wrist_target(0.5, 2.5, -3.0, 3.0) == pytest.approx(0.5)  # 0.5 + π is beyond
    assert w.wrist_target(0.5 + 3 * np.pi, 0.0, -3.0, 3.0) == pytest.approx(0.5)
    assert w.wrist_target(2.0, -2.8, -3.0, 3.0) == pytest.approx(2.0 - np.pi)
    assert w.wrist_target(5.0, 0.0, 4.0, 4.5) == pytest.approx(4.5)  # none within: a limit


def test_opening_vector_joins_the_fingers_across_their_axis():
    gripper = np.zeros((20, 20), bool)
    depth = np.full((20, 20), 1.0, np.float32)
    gripper[2:8, 6:14] = True  # the gripper's body, near the wrist
    gripper[8:18, 6:8] = True  # left finger, nearer
    gripper[8:18, 12:14] = True  # right finger, farther
    depth[:, 10:] = 1.05
    finger = np.array([0.0, 10.0, 0.0])  # down the image
    o = opening_vector(gripper, depth, finger)
    assert o[1] == pytest.approx(0.0, abs=0.6)
    # A line: either sense, the farther finger at larger u.
    assert abs(o[0]) == pytest.approx(6.0) and o[2] / o[0] == pytest.approx(0.05 / 6, rel=0.1)
    assert opening_vector(gripper, np.full((20, 20), np.nan, np.float32), finger) is None
    assert opening_vector(gripper, depth, np.zeros(3)) is None


@pytest.mark.parametrize("plane", ["fingers", "table"])
def test_a_real_sweep_turns_the_opening_across_the_block(plane):
    """Real renders: the red block at eight yaws on the table, the hand pointing down above
    it. From the block's image (arm at home) and six looks at the hand turned about its
    fingers, the agent's turn for an opening at right angles to the block's main axis puts
    the opening along the block's short side, by the experimenter's poses: with the angles
    read across the fingers as seen (``wrist``), or across the table's normal fitted from
    depth round the block (``closed-loop``'s transverse turn, ``surface_normal``)."""
    from pps_drake.perception.masks import surface_fit

    scenario = LoadScenario("grasp")
    workcell = MakeWorkcell(scenario)
    context = workcell.CreateDefaultContext()
    FixDefaultCommands(workcell, context, scenario)
    plant = GetPlant(workcell)
    plant_context = plant.GetMyMutableContextFromRoot(context)
    robot = plant.GetModelInstanceByName(ROBOT)
    block = plant.GetBodyByName("red_block", plant.GetModelInstanceByName("red_block"))
    z = plant.EvalBodyPoseInWorld(plant_context, block).translation()[2]
    kinematics = robot_plant(scenario)
    q_home = np.array(scenario.initial_arm_position)
    x, y = 0.75, 0.45
    q_above = gripper_down_at(kinematics, [x, y, scenario.table_top_height + 0.14], q_home)
    k = 95.0  # pixels per metre, about the grasp graphs' depth_scale

    def view(q):
        plant.SetPositions(plant_context, robot, np.r_[q, finger_positions(1.0)])
        rgb = workcell.GetOutputPort("camera0.rgb_image").Eval(context).data[..., :3]
        depth = workcell.GetOutputPort("camera0.depth_image").Eval(context).data[..., 0]
        return np.array(rgb), without_depth_edges(np.array(depth))

    plant.SetFreeBodyPose(plant_context, block, RigidTransform([5.0, 5.0, -5.0]))
    empty, _ = view(q_home)
    turns = np.radians(np.arange(0, 180, 30))
    errors = []
    for yaw in np.radians(np.arange(0, 180, 22.5)):
        X_WB = RigidTransform(RotationMatrix.MakeZRotation(yaw), [x, y, z])
        plant.SetFreeBodyPose(plant_context, block, X_WB)
        rgb, depth = view(q_home)
        change = np.linalg.norm(rgb.astype(float) - empty.astype(float), axis=-1) > 30
        target = TargetView.from_image(change & ~gripper_segment(rgb), depth)
        normal = None
        if plane == "table":
            surface = surface_fit(target.mask, target.depth)
            normal = w.surface_normal(surface, target.centre[:2], k)
        looks = []
        for turn in turns:
            q = q_above.copy()
            q[6] += turn
            rgb, depth = view(q)
            gripper = gripper_segment(rgb)
            finger = seen_finger_vector(gripper, depth, np.array([0.0, 1.0, 0.0]))
            opening = scaled(opening_vector(gripper, depth, finger), k)
            finger = scaled(finger, k) if normal is None else normal
            looks.append((w.cross_angle(opening, finger), np.linalg.norm(opening), finger))
        model = w.fit_wrist_sweep(turns, [a for a, _, _ in looks], [n for _, n, _ in looks])
        finger = max(looks, key=lambda look: look[1])[2]
        vs, us = np.nonzero(target.mask & np.isfinite(target.depth))
        axis, _ = w.target_axis(scaled(np.column_stack([us, vs, target.depth[vs, us]]), k), finger)
        q = q_above.copy()
        q[6] += model.turn_for(axis + np.pi / 2)
        kinematics_context = kinematics.CreateDefaultContext()
        kinematics.SetPositions(kinematics_context, np.r_[q, finger_positions(1.0)])
        frame = kinematics.GetFrameByName(FINGERTIP_FRAME)
        opening_line = frame.CalcPoseInWorld(kinematics_context).rotation().matrix()[:2, 1]
        short_side = np.array([np.cos(yaw), np.sin(yaw)])
        cosine = abs(opening_line @ short_side) / np.linalg.norm(opening_line)
        errors.append(math.degrees(math.acos(min(1.0, cosine))))
    assert np.median(errors) < 10
    assert sum(e < 15 for e in errors) >= 6, errors


def test_the_blocks_top_centre_lies_over_its_middle_where_its_pixels_mean_leans():
    """Real renders of the red block at six placements, seen as at the first look: the
    centre of its top (``surface_fit``, ``top_centre``) lies within 0.8 cm of the block's
    upright axis (the experimenter's pose through the camera's model), while the mean of its
    visible pixels, c_t, leans towards the camera by more than the 0.65 cm the open fingers
    leave either side of the block's short side."""
    from pps_drake.agent.perception import segment
    from pps_drake.perception.masks import surface_fit, top_centre

    scenario = LoadScenario("grasp")
    workcell = MakeWorkcell(scenario)
    context = workcell.CreateDefaultContext()
    FixDefaultCommands(workcell, context, scenario)
    plant = GetPlant(workcell)
    plant_context = plant.GetMyMutableContextFromRoot(context)
    block = plant.GetBodyByName("red_block", plant.GetModelInstanceByName("red_block"))
    z = plant.EvalBodyPoseInWorld(plant_context, block).translation()[2]
    camera = scenario.cameras["camera0"]
    color, _ = camera.MakeCameras()
    X_CW = (
        camera.X_PB.GetDeterministicValue() @ color.core().sensor_pose_in_camera_body()
    ).inverse()
    intrinsics = color.core().intrinsics()

    def seen(p):  # the camera's model, (u, v, d) with d in metres
        c = X_CW @ np.asarray(p)
        u = intrinsics.center_x() + intrinsics.focal_x() * c[0] / c[2]
        return np.array([u, intrinsics.center_y() + intrinsics.focal_y() * c[1] / c[2], c[2]])

    def view():
        rgb = workcell.GetOutputPort("camera0.rgb_image").Eval(context).data[..., :3]
        depth = workcell.GetOutputPort("camera0.depth_image").Eval(context).data[..., 0]
        return np.array(rgb), np.array(depth)

    plant.SetFreeBodyPose(plant_context, block, RigidTransform([5.0, 5.0, -5.0]))
    empty, _ = view()
    k = 100.0
    tops, means = [], []
    for x, y, yaw in [(0.6, 0.15, 0.3), (0.7, 0.3, 1.2), (0.78, 0.42, 2.0), (0.65, 0.4, 2.8),
                      (0.74, 0.2, 0.8), (0.58, 0.32, 1.6)]:  # fmt: skip
        plant.SetFreeBodyPose(
            plant_context, block, RigidTransform(RotationMatrix.MakeZRotation(yaw), [x, y, z])
        )
        rgb, depth = view()
        target = TargetView.from_image(segment(rgb, empty, 1)[0], depth)  # as the agent does
        coef = surface_fit(target.mask, target.depth)
        top = top_centre(target.mask, target.depth, coef)
        axis = scaled(np.array([seen([x, y, h]) for h in np.linspace(0.7, 0.9, 201)]), k)
        per_m = np.linalg.norm(seen([x + 0.05, y, 0.78]) - seen([x - 0.05, y, 0.78])) / 0.1
        for point, kept in ((top, tops), (target.centre, means)):
            gap = np.min(np.linalg.norm(axis - scaled(point, k), axis=1))
            kept.append(100 * gap / per_m)  # cm from the block's upright axis
    assert np.median(tops) < 0.8 and max(tops) < 1.2, tops
    assert np.median(means) > 0.65 and np.median(means) > 2 * np.median(tops), means
