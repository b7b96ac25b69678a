"""``planning.place``: which object of a look is a flat mark, where a block standing on the
mark would be held, the node to carry it to, and whether a block let go of stands on the mark
(Experiment 3, ours)."""

import numpy as np
import pytest

from pps_drake.planning import place as p
from pps_drake.planning.grasp import scaled

FLOOR = np.array([0.0, 0.0, 1 / 1.5])  # a floor facing the camera 1.5 m away: 1/d = 1/1.5


def _scene(height: float, noise: float = 0.0, seed: int = 0):
    """A 10 x 10 pixel object standing ``height`` m in front of FLOOR, depth noise added."""
    depth = np.full((40, 40), 1.5)
    mask = np.zeros((40, 40), bool)
    mask[15:25, 15:25] = True
    depth[mask] -= height
    depth += np.random.default_rng(seed).normal(0, noise, depth.shape)
    return mask, depth


def test_a_mark_rises_less_than_flat_rise_and_a_block_more_despite_a_noisy_edge():
    mark, depth = _scene(0.004, noise=0.001)
    depth[15, 15] = 1.5 - 0.05  # one pixel of its edge reads 5 cm high
    assert p.rise(mark, depth, FLOOR) == pytest.approx(0.004, abs=0.003)
    assert p.rise(mark, depth, FLOOR) < p.FLAT_RISE
    block, depth = _scene(0.06, noise=0.001)
    assert p.rise(block, depth, FLOOR) > p.FLAT_RISE
    assert p.rise(np.zeros((40, 40), bool), depth, FLOOR) is None


def test_the_base_lies_on_the_floor_beneath_the_top_and_the_goal_half_way_up_from_the_mark():
    """With the normal towards the camera (scaled (0, 0, -1)), a top 6 cm in front of the
    floor has its base on the floor beneath it; the carry's goal for a mark on the floor
    elsewhere is that mark raised by half the rise, 3 cm."""
    k, up = 100.0, np.array([0.0, 0.0, -1.0])
    top = np.array([20.0, 20.0, 1.44])
    base = p.base_point(top, up, FLOOR, k)
    assert base == pytest.approx([20.0, 20.0, 1.5], abs=0.02)
    mark = np.array([30.0, 25.0, 1.5])
    goal = p.carry_goal(mark, top, base, k)
    assert goal == pytest.approx(scaled(np.array([30.0, 25.0, 1.47]), k), abs=0.05)
    assert p.base_point(top, -up, FLOOR, k) is None  # "up" away from the floor meets nothing


def test_the_carry_node_is_the_nearest_of_the_nodes_given_with_a_tip_seen():
    tips = np.array([[0.0, 0.0, 0.0], [5.0, 0.0, 0.0], [np.nan] * 3, [1.0, 1.0, 0.0]])
    assert p.carry_node(tips, np.array([0.9, 0.9, 0.0]), np.array([0, 1, 3])) == 3
    assert p.carry_node(tips, np.array([0.9, 0.9, 0.0]), np.array([0, 1])) == 0
    assert p.carry_node(tips, np.zeros(3), np.array([2])) is None
    assert p.carry_node(tips, np.zeros(3), np.array([], int)) is None


def test_on_mark_holds_within_the_share_of_the_marks_seen_extent_an_ellipse_too():
    """A disc seen at a slant: an ellipse 20 pixels across and 8 high about (20, 20)."""
    vs, us = np.mgrid[0:40, 0:40]
    mark = ((us - 20) / 10) ** 2 + ((vs - 20) / 4) ** 2 <= 1
    assert p.mark_share(np.array([20.0, 20.0]), mark) == pytest.approx(0.0)
    assert p.mark_share(np.array([30.0, 20.0]), mark) == pytest.approx(1.0, abs=0.06)  # its rim
    assert p.mark_share(np.array([20.0, 24.0]), mark) == pytest.approx(1.0, abs=0.08)
    assert p.on_mark(np.array([27.0, 20.0]), mark)  # 0.7 of the way out across
    assert not p.on_mark(np.array([28.0, 20.0]), mark)  # 0.8: beyond 0.75
    assert p.on_mark(np.array([20.0, 22.0]), mark)  # 0.5 of the way up
    assert not p.on_mark(np.array([20.0, 24.0]), mark)  # at its rim
    assert not p.on_mark(np.array([20.0, 20.0]), np.zeros((40, 40), bool))  # no mark seen


def test_the_level_nodes_point_their_fingers_within_the_tilt_of_the_fingers_held():
    tilt = np.radians([0.0, 20.0, 40.0, 90.0])
    fingers = np.column_stack([np.sin(tilt), np.cos(tilt), np.zeros(4)]) * 10
    fingers = np.vstack([fingers, [np.nan] * 3, [0.0, -10.0, 0.0]])  # unseen; pointing back
    assert p.level_nodes(fingers, np.array([0.0, 3.0, 0.0]), 30.0).tolist() == [0, 1]
    assert p.level_nodes(fingers, np.array([0.0, 3.0, 0.0]), 45.0).tolist() == [0, 1, 2]


def test_a_firm_grip_holds_the_fingers_half_apart_or_more():
    """Fingers opened fully and closed by the reflex across the red block's 4.3 cm side stop
    near 0.6 open; on its edge or corner they close on to 0.1-0.4, on nothing mostly to near
    0. From a half opening, half of that."""
    assert p.firm_grip(0.62, 1.0) and p.firm_grip(0.5, 1.0) and p.firm_grip(0.9, 1.0)
    assert not p.firm_grip(0.3, 1.0) and not p.firm_grip(0.0, 1.0)
    assert p.firm_grip(0.3, 0.5) and not p.firm_grip(0.2, 0.5)
