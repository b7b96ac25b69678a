"""Carry and place in the real workcell (Experiment 3, ours): the agent tells the flat mark
from the block at its first look, carries a block it perceives it holds along the graph to
the node whose hand lies over the mark, lets go and sees it stand there; the experimenter's
ground truth agrees. A trial whose grasp fails carries nothing."""

import dataclasses

import numpy as np
from helpers import PAD_CENTRE_BEHIND_TIP, gripper_down_at, robot_plant
from test_grasp_agent import BLOCK_HEIGHT, BLOCK_XY, _chain_graph

from pps_drake.agent.knowledge import Knowledge
from pps_drake.agent.state import Task
from pps_drake.experiments.grasp_trial import GraspSetting
from pps_drake.experiments.place_trial import MARK_APART, in_view, place_placements, run_place_trial
from pps_drake.graph.pps_graph import PpsGraph
from pps_drake.workcell.collision import FeasibilityChecker
from pps_drake.workcell.scenario import LoadScenario, ObjectPlacement

MARK_XY = (0.62, 0.25)
FINGER = (0.0, 8.0, 0.01)  # a finger vector (u, v, d) for every node: the lift's length


def _carry_setting(scenario, over_mark: float) -> GraspSetting:
    """A chain of home, above the block, down at it (the beam 1.5 cm below its top) and, one
    edge from above the block, the hand over the mark with the held block's base
    ``over_mark`` m above the table; the fingers across the block's short side."""
    plant = robot_plant(scenario)
    table = scenario.table_top_height
    across = {"fingers_along": [1, 0, 0], "along_tolerance": 0.05}
    q_home = np.array(scenario.initial_arm_position)
    tip = table + BLOCK_HEIGHT - 0.015 - PAD_CENTRE_BEHIND_TIP  # the fingertips, grasping
    q_above = gripper_down_at(plant, [*BLOCK_XY, table + BLOCK_HEIGHT + 0.15], q_home, **across)
    q_down = gripper_down_at(plant, [*BLOCK_XY, tip], q_above, **across)
    q_over = gripper_down_at(plant, [*MARK_XY, tip + over_mark], q_above, **across)
    graph = _chain_graph(scenario, [q_home, q_above, q_down, q_over])
    percepts = dataclasses.replace(
        graph.cameras["camera0"], finger=np.tile(np.array(FINGER), (4, 1))
    )
    edges = np.array(sorted({*map(tuple, graph.edges.tolist()), (1, 3), (3, 1)}))
    graph = PpsGraph(q=graph.q, edges=edges, cameras={"camera0": percepts}, info=graph.info)
    return GraspSetting(scenario, graph, 0, np.zeros(2), np.ones(2), FeasibilityChecker(scenario))


def test_a_block_grasped_is_carried_to_the_mark_let_go_and_seen_standing_on_it():
    scenario = LoadScenario("grasp")
    scenario.objects = {}
    setting = _carry_setting(scenario, over_mark=0.01)
    replay = {"path": [0, 1], "n_f": 2, "q_final": None}
    task = Task("place", method="closed-loop", opening=1.0, replay=replay)
    block, mark = ObjectPlacement(*BLOCK_XY, 0.0), ObjectPlacement(*MARK_XY)
    record = run_place_trial(setting, Knowledge(), task, block, mark)
    place, truth = record["place"], record["truth"]
    # The first look told the flat mark from the block: the target is the block.
    assert place["mark_centre"] is not None and place["mark_pixels"] > 10
    assert np.linalg.norm(np.subtract(record["target_centre"][:2], place["mark_centre"][:2])) > 10
    # It perceived its grasp and carried the block to the node over the mark, along edges.
    assert record["perceived_grasp"] and truth["grasp"]
    assert place["carry"] == [1, 3] and place["above"] == 3
    # This chain has no local models: the lowering ends where the carry did, and the block,
    # a centimetre over the mark, is let go there; it stands on the mark, the agent sees.
    assert place["lowered"] == "hand unseen"
    assert truth["carried"] and not truth["dropped"]
    assert truth["place"] and truth["place_error_cm"] < 3.0 and truth["place_tilt_deg"] < 10
    # The mark, which nothing can touch, lies where it was put.
    assert np.allclose(truth["mark_end"][:2], MARK_XY, atol=1e-6)
    assert record["mark_placement"] == list(MARK_XY)
    # The same carry with the mark 6 cm to the side: the block stands off it, and the agent
    # sees it off the mark, farther out than the block it saw on it.
    beside = ObjectPlacement(MARK_XY[0], MARK_XY[1] - 0.06)
    off = run_place_trial(setting, Knowledge(), task, block, beside)
    assert off["truth"]["carried"] and not off["truth"]["place"]
    assert off["truth"]["place_error_cm"] > 4.0
    assert off["place"]["perceived_place"] is False
    assert off["place"]["mark_share"] > 1.0 > place["mark_share"]


def test_a_trial_without_a_grasp_carries_nothing():
    """The block stands 10 cm from where the hand closes: no grasp, no carry; the trial ends
    as a grasp trial does, the hand back home."""
    scenario = LoadScenario("grasp")
    scenario.objects = {}
    setting = _carry_setting(scenario, over_mark=0.01)
    replay = {"path": [0, 1], "n_f": 2, "q_final": None}
    task = Task("place", method="closed-loop", opening=1.0, replay=replay)
    away = ObjectPlacement(BLOCK_XY[0] - 0.10, BLOCK_XY[1], 0.0)
    record = run_place_trial(setting, Knowledge(), task, away, ObjectPlacement(*MARK_XY))
    assert not record["perceived_grasp"] and record["place"]["why"] == "no grasp perceived"
    assert record["place"]["carry"] is None and not record["truth"]["carried"]
    assert not record["truth"]["place"] and record["end_iou"] is not None


def test_the_experimenter_draws_marks_in_view_and_apart_from_the_block():
    """``place_placements``: every mark it draws lies in the camera's view (its centre
    projects inside the image) and 15 cm or more from the block; a given mark stays, the
    block drawn apart from it."""
    scenario = LoadScenario("grasp")
    scenario.objects = {}
    setting = _carry_setting(scenario, over_mark=0.01)
    setting.lower, setting.upper = np.array([0.55, 0.1]), np.array([0.95, 0.75])
    rng, mark_rng = np.random.default_rng(0), np.random.default_rng(1)
    for _ in range(20):
        block, mark = place_placements(setting, rng, mark_rng)
        assert np.hypot(block.x - mark.x, block.y - mark.y) >= MARK_APART
        assert in_view(setting, mark)
    fixed = ObjectPlacement(*MARK_XY)
    for _ in range(5):
        block, mark = place_placements(setting, rng, mark_rng, fixed)
        assert mark is fixed and np.hypot(block.x - mark.x, block.y - mark.y) >= MARK_APART
    assert in_view(setting, ObjectPlacement(0.8, 0.45))  # the table's middle
    assert not in_view(setting, ObjectPlacement(1.6, 1.2))  # behind the camera


def test_a_mark_near_the_tables_edge_is_told_flat_by_the_table_round_it():
    """Rendered far out on the table, within 10 cm of its far edge, the mark is a few dozen
    pixels. The table is fitted round it within ``MARK_RING``, and the mark then rises
    under FLAT_RISE. With ``surface_fit``'s own 24-pixel ring, the fit reaches past the
    table's edge and the same mark seemed to rise 2-10 cm. The block beside it rises as
    high either way."""
    from pps_drake.agent.perception import segment
    from pps_drake.agent.place import MARK_RING
    from pps_drake.perception.masks import surface_fit, without_depth_edges
    from pps_drake.planning.place import FLAT_RISE, rise
    from pps_drake.workcell.workcell import MakeWorkcell

    def render(objects):
        scenario = LoadScenario("grasp")
        workcell = MakeWorkcell(dataclasses.replace(scenario, objects=objects))
        context = workcell.CreateDefaultContext()
        rgb = workcell.GetOutputPort("camera0.rgb_image").Eval(context).data[..., :3]
        depth = workcell.GetOutputPort("camera0.depth_image").Eval(context).data[..., 0]
        return np.array(rgb), without_depth_edges(np.array(depth))

    empty, _ = render({})
    objects = {
        "red_block": ObjectPlacement(0.78, 0.61, 0.3),
        "blue_mark": ObjectPlacement(0.9, 0.1),
    }
    rgb, depth = render(objects)
    found = segment(rgb, empty, None)
    blue = [m for m in found if rgb[m].mean(axis=0)[2] > 2 * rgb[m].mean(axis=0)[0]]
    red = [m for m in found if rgb[m].mean(axis=0)[0] > 2 * rgb[m].mean(axis=0)[2]]
    assert len(blue) == 1 and len(red) == 1 and blue[0].sum() < 80
    mark, block = blue[0], red[0]
    around = np.where(block, np.nan, depth)
    assert rise(mark, depth, surface_fit(mark, around, outer=MARK_RING)) < FLAT_RISE
    assert rise(mark, depth, surface_fit(mark, around)) > FLAT_RISE  # the 24-pixel ring
    for outer in (MARK_RING, 24):
        assert (
            rise(block, depth, surface_fit(block, np.where(mark, np.nan, depth), outer=outer))
            > 0.05
        )
