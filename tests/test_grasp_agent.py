"""The agent's grasp trials in the real workcell (grasp paper §V): a reflex grasp the agent
detects from its images and lets go of, judged against the plant's ground truth."""

import dataclasses

import numpy as np
import pytest
from helpers import PAD_CENTRE_BEHIND_TIP, gripper_down_at, robot_plant

from pps_drake.agent.knowledge import Knowledge
from pps_drake.agent.perception import followed_hand
from pps_drake.agent.state import JOINT_SPEED, Task
from pps_drake.experiments.grasp_trial import TARGET, GraspSetting, run_grasp_trial
from pps_drake.graph.percepts import PerceptRenderer
from pps_drake.graph.pps_graph import CameraPercepts, GraphInfo, PpsGraph
from pps_drake.perception.masks import arm_segment, background_image
from pps_drake.workcell.collision import FeasibilityChecker
from pps_drake.workcell.scenario import DumpScenario, LoadScenario, ObjectPlacement

BLOCK_XY = (0.72, 0.45)
BLOCK_HEIGHT = 0.06


def _percepts(views, finger: np.ndarray) -> CameraPercepts:
    """A grasp graph's camera percepts from rendered node views and finger vectors."""
    return CameraPercepts(
        rgb=np.stack([v.rgb for v in views]),
        gripper=np.stack([v.gripper for v in views]),
        robot=np.stack([v.gripper for v in views]),
        swept=None,
        depth=np.stack([v.depth for v in views]).astype(np.float32),
        hand_centre=np.array([v.hand_centre for v in views], float),
        finger=finger,
    )


def _chain_graph(scenario, qs) -> PpsGraph:
    """A graph of the configurations ``qs`` joined in a chain, its node percepts rendered
    as a build renders them (no finger directions: a replayed trial needs none)."""
    renderer = PerceptRenderer(scenario)
    views = [renderer.observe(q, 1.0 + k)["camera0"] for k, q in enumerate(qs)]
    percepts = _percepts(views, np.full((len(qs), 3), np.nan))
    pairs = [(k, k + 1) for k in range(len(qs) - 1)]
    edges = np.array(sorted(pairs + [(j, i) for i, j in pairs]))
    info = GraphInfo(kind="sampled", seed=0, scenario_yaml=DumpScenario(scenario))
    return PpsGraph(q=np.array(qs), edges=edges, cameras={"camera0": percepts}, info=info)


def test_an_object_follows_the_hand_when_it_has_left_its_place_for_the_hand():
    hand = np.zeros((40, 40), bool)
    hand[5:15, 18:22] = True  # the fingers, 10 rows down from the top
    hand_uv = np.array([20.0, 5.0])  # the hand's centre at n_p (u, v), above the fingers
    target_uv = np.array([20.0, 30.0])  # where the block stood
    held = np.zeros_like(hand)
    held[16:21, 17:23] = True  # just below the fingertips, as near its old place as the hand
    assert followed_hand(held, hand, hand_uv, target_uv) is True
    edge = np.zeros_like(hand)
    edge[0:2, 5:9] = True  # beside fingers that have left the image: nearer the hand's centre
    assert followed_hand(edge, hand, hand_uv, target_uv) is True
    knocked = np.zeros_like(hand)
    knocked[28:33, 30:36] = True  # moved, but lies apart from the hand
    assert followed_hand(knocked, hand, hand_uv, target_uv) is False
    stayed = np.zeros_like(hand)
    stayed[28:33, 17:24] = True  # where it stood
    near = hand.copy()
    near[15:27, 18:22] = True  # fingers reaching down to it
    assert followed_hand(stayed, near, hand_uv, target_uv) is False
    assert followed_hand(np.zeros_like(hand), hand, hand_uv, target_uv) is None  # unseen


def down_at_block_setting(scenario) -> GraspSetting:
    """A three-node chain (home, above the block's place, down at it) in ``scenario``, the
    fingers across the block's 4.5 cm side (its x axis at yaw 0), the beam 1.5 cm below its
    top."""
    plant = robot_plant(scenario)
    centre = scenario.table_top_height + BLOCK_HEIGHT / 2
    q_home = np.array(scenario.initial_arm_position)
    across = {"fingers_along": [1, 0, 0], "along_tolerance": 0.05}
    q_above = gripper_down_at(plant, [*BLOCK_XY, centre + 0.15], q_home, **across)
    q_down = gripper_down_at(
        plant, [*BLOCK_XY, centre + 0.015 - PAD_CENTRE_BEHIND_TIP], q_above, **across
    )
    graph = _chain_graph(scenario, [q_home, q_above, q_down])
    return GraspSetting(scenario, graph, 0, np.zeros(2), np.ones(2), FeasibilityChecker(scenario))


def test_a_reflex_grasp_is_perceived_from_images_and_let_go():
    scenario = LoadScenario("grasp")
    scenario.objects = {}
    setting = down_at_block_setting(scenario)
    task = Task("grasp", opening=1.0, replay={"path": [0, 1], "n_f": 2, "q_final": None})
    record = run_grasp_trial(setting, Knowledge(), task, ObjectPlacement(*BLOCK_XY, 0.0))
    truth = record["truth"]
    # The plant: the reflex closed on the block, which followed the hand up to n_p.
    assert truth["grasp"] and truth["reach"] and not truth["palmar_bump"]
    assert any(TARGET in c["by"] for c in truth["closures"])
    assert truth["object_shift"] > 0.5 * truth["hand_shift"] > 0.04
    # The experimenter's measures of the motion to the grasp: two edges with one rest
    # between them (the agent settles at every node), their joint-space length.
    q = setting.graph.q
    edges = np.linalg.norm(q[1] - q[0]) + np.linalg.norm(q[2] - q[1])
    motion = truth["motion"]
    assert motion["stops"] == 1
    assert motion["path_rad"] == pytest.approx(edges, rel=0.1)
    assert motion["duration_s"] > edges / JOINT_SPEED
    # The agent: its reflex held the hand closed on something, and the object's mask
    # followed the hand.
    assert record["reflex_held"] and record["hand_closed"]
    assert 0.3 < record["opening_measured"] < 0.95
    assert record["object_followed_hand"] and record["perceived_grasp"]
    # Let go at n_p (14 cm up), it drops back onto the table, standing or on its side (its
    # origin 0 or 2.25 cm above the top), and stays there as the arm goes home.
    assert -0.01 < truth["pose_end"][2] - scenario.table_top_height < 0.03
    assert record["end_iou"] is not None


def test_a_reach_that_misses_the_block_is_no_grasp():
    scenario = LoadScenario("grasp")
    scenario.objects = {}
    plant = robot_plant(scenario)
    q_home = np.array(scenario.initial_arm_position)
    aside = [BLOCK_XY[0], BLOCK_XY[1] + 0.2, scenario.table_top_height + 0.05]
    q_aside = gripper_down_at(plant, aside, q_home)
    graph = _chain_graph(scenario, [q_home, q_aside])
    setting = GraspSetting(
        scenario, graph, 0, np.zeros(2), np.ones(2), FeasibilityChecker(scenario)
    )
    task = Task("grasp", opening=1.0, replay={"path": [0], "n_f": 1, "q_final": None})
    record = run_grasp_trial(setting, Knowledge(), task, ObjectPlacement(*BLOCK_XY, 0.0))
    truth = record["truth"]
    assert not truth["grasp"] and not truth["reach"] and not truth["closures"]
    assert not record["hand_closed"] and not record["reflex_held"]
    assert not record["perceived_grasp"]
    assert record["end_iou"] > 0.8  # the block stands where it stood


# A reach of a sampled grasp graph (seed 1, development) whose last move breaks the beam with
# the block between the fingers and knocks it away: home, one node, the final node.
PALMAR_BUMP_PATH = [
    [0.12774826901336647, -0.32361026990779174, -0.4604615720809115, 1.4303575270884141,
     -0.4450165549118351, 0.9695055522215944, -0.4805948432632776],
    [0.07885811054039707, 0.004564832660004722, -0.7301127489841153, 1.704562420752446,
     -1.337979325017342, 0.41480323540707614, -1.5278050606295996],
    [0.666178237140077, -0.2151604155827091, -0.7711719143983493, 1.9477533922014834,
     -1.721310040931892, -0.06252660872377669, -2.729377771789468],
]  # fmt: skip
PALMAR_BUMP_BLOCK = (0.6148750124176139, 0.4833992366087335, 6.177669108410802)


def test_a_palmar_bump_is_told_from_a_grasp():
    scenario = LoadScenario("grasp")
    scenario.objects = {}
    graph = _chain_graph(scenario, [np.array(q) for q in PALMAR_BUMP_PATH])
    setting = GraspSetting(
        scenario, graph, 0, np.zeros(2), np.ones(2), FeasibilityChecker(scenario)
    )
    task = Task("grasp", opening=1.0, replay={"path": [0, 1], "n_f": 2, "q_final": None})
    record = run_grasp_trial(setting, Knowledge(), task, ObjectPlacement(*PALMAR_BUMP_BLOCK))
    truth = record["truth"]
    # The block broke the beam and the reflex closed, but it did not stay in the hand.
    assert [c["by"] for c in truth["closures"]][:1] == [[TARGET]]
    assert truth["palmar_bump"] and truth["reach"] and not truth["grasp"]
    assert truth["held_shift"] > 0.1 and truth["object_shift"] < 0.5 * truth["hand_shift"]
    # The agent felt its reflex close the hand, but saw the block stay behind: no grasp.
    assert record["reflex_held"] and record["object_followed_hand"] is False
    assert not record["perceived_grasp"]


# The home node of a sampled grasp graph (seed 1, development): its arm hides part of a
# block standing at PARTLY_HIDDEN, whose change mask the arm's flickering edge then altered
# from one look to the next (IOU 0.62 between two looks at an untouched block).
HOME = [-0.40354825406780714, -0.5645484550306799, -0.0747323727042854, 1.2576147765472365,
        -0.08592167818698576, 0.879453702585236, 0.0755137906421024]  # fmt: skip
PARTLY_HIDDEN = (0.6215, 0.38, 3.78)


def test_a_block_beside_the_arm_is_judged_on_its_pixels_clear_of_the_arm():
    scenario = LoadScenario("grasp")
    scenario.objects = {}
    plant = robot_plant(scenario)
    renderer = PerceptRenderer(scenario)
    low, high = plant.GetPositionLowerLimits()[:7], plant.GetPositionUpperLimits()[:7]
    anywhere = np.random.default_rng(0).uniform(low, high, (15, 7))
    views = [renderer.observe(q, 0.1 * k)["camera0"].rgb for k, q in enumerate(anywhere)]
    background = background_image(np.stack(views))
    q_home = np.array(HOME)
    graph = _chain_graph(scenario, [q_home, q_home + np.r_[0.3, np.zeros(6)]])
    percepts = graph.cameras["camera0"]
    # The robot's segment at each node, as a build finds it against the background.
    pairs = zip(percepts.rgb, percepts.gripper, strict=True)
    robot = np.stack([arm_segment(rgb, background, g) | g for rgb, g in pairs])
    graph.cameras["camera0"] = dataclasses.replace(percepts, robot=robot)
    checker = FeasibilityChecker(scenario)
    setting = GraspSetting(scenario, graph, 0, np.zeros(2), np.ones(2), checker)
    away = {"path": [0], "n_f": 1, "q_final": None}  # a move that leaves the block alone
    record = run_grasp_trial(
        setting, Knowledge(), Task("grasp", replay=away), ObjectPlacement(*PARTLY_HIDDEN)
    )
    assert not record["truth"]["reach"]  # the plant: untouched
    assert record["target_pixels"] < 70  # a block seen whole covers about a hundred
    # The agent: the same block at both looks and at the end, where the arm leaves it clear.
    assert record["start_iou"] > 0.95 and record["end_iou"] > 0.95


def test_a_practice_that_plans_nothing_stops_after_its_first_batch():
    import pytest

    from pps_drake.experiments.grasp import PRACTICE_BATCH, _check_plans
    from pps_drake.experiments.results import ExperimentError

    graph = PpsGraph(np.zeros((3, 7)), np.array([[1, 2], [2, 1]]), {}, None)
    nothing = [{"trial": t, "plan": None} for t in range(PRACTICE_BATCH)]
    _check_plans(nothing[:-1], graph, "g.h5", 0)  # the first batch is not over yet
    with pytest.raises(ExperimentError, match="planned no grasp in its first 10 trials from home"):
        _check_plans(nothing, graph, "g.h5", 0)
    _check_plans([*nothing[1:], {"trial": 0, "plan": {"path": [1]}}], graph, "g.h5", 0)


def test_first_attempts_are_counted_apart_from_retried_grasps():
    """closed-loop's trial records the attempts that ended without the reflex; a grasp
    after one of them is a grasp within its attempts, not on the first."""
    from pps_drake.experiments.grasp_outcomes import attempts_summary, attempts_used, first_attempt

    def trial(grasp: bool, failed: int) -> dict:
        attempts = [{"n_p": 1, "n_f": 2, "why": "no reflex"}] * failed
        return {"truth": {"grasp": grasp}, "perceived_grasp": grasp, "attempts": attempts}

    records = [trial(True, 0), trial(True, 1), trial(True, 2), trial(False, 3), trial(False, 0)]
    assert [attempts_used(r) for r in records] == [1, 2, 3, 3, 1]
    first = first_attempt(records, (None, None))
    assert first["ground_truth"]["count"] == 1 and first["ground_truth"]["n"] == 5
    assert first["perceived"]["count"] == 1 and first["agreement"]["count"] == 5
    summary = attempts_summary(records)
    assert summary["trials_by_attempts"] == {"1": 2, "2": 1, "3": 2} and summary["mean"] == 2.0
    assert first_attempt([{"truth": {"grasp": True}}], (None, None))["ground_truth"]["count"] == 1


def test_a_repeat_puts_the_block_back_a_few_millimetres_off_its_source():
    """Experiment 1's repeats are new trials, not their source again: each re-placement is
    within REPLACE_XY and REPLACE_YAW of the source, differs from it and from the others,
    and is the same for the same seed."""
    from pps_drake.experiments.grasp_repeats import REPEATS, REPLACE_XY, REPLACE_YAW, replaced

    source = [0.7, 0.3, 1.0]
    placements = [replaced(source, 4, 17, k) for k in range(REPEATS)]
    assert placements == [replaced(source, 4, 17, k) for k in range(REPEATS)]
    assert len({tuple(p) for p in placements}) == REPEATS
    for x, y, yaw in placements:
        offset = np.hypot(x - source[0], y - source[1])
        assert 0 < offset <= REPLACE_XY and abs(yaw - source[2]) <= REPLACE_YAW
    assert replaced(source, 5, 17, 0) != placements[0]  # another seed, another placement
