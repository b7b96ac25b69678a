"""``closed-loop`` in the real workcell: a beam break halts the final move within one control
period, and the target is re-found, by its colour, where a push has moved it."""

import numpy as np
from helpers import fingertip_positions, gripper_down_at, robot_plant
from test_grasp_agent import BLOCK_HEIGHT, BLOCK_XY, _chain_graph

from pps_drake.agent.grasp_planner import CLEAR_PX, GraspPlanner
from pps_drake.agent.knowledge import Knowledge
from pps_drake.agent.looks import TargetView
from pps_drake.agent.perception import refind_target, segment, target_moved
from pps_drake.agent.state import DECISION_PERIOD, Task
from pps_drake.experiments.grasp_trial import TARGET, GraspSetting, run_grasp_trial
from pps_drake.experiments.world import trial_world
from pps_drake.graph.pps_graph import CameraPercepts, PpsGraph
from pps_drake.perception.masks import colour_of, gripper_segment, near
from pps_drake.planning.grasp import best_aligned_edge, reach_candidates
from pps_drake.workcell.collision import FeasibilityChecker
from pps_drake.workcell.scenario import LoadScenario, ObjectPlacement


def _through_block_setting(scenario):
    """Home, 15 cm above the block, and a final node with the fingertips 1 cm above the
    table: the final move passes the beam through the block's top and goes on below."""
    plant = robot_plant(scenario)
    centre = scenario.table_top_height + BLOCK_HEIGHT / 2
    q_home = np.array(scenario.initial_arm_position)
    across = {"fingers_along": [1, 0, 0], "along_tolerance": 0.05}
    q_above = gripper_down_at(plant, [*BLOCK_XY, centre + 0.15], q_home, **across)
    deep = scenario.table_top_height + 0.01
    q_deep = gripper_down_at(plant, [*BLOCK_XY, deep], q_above, **across)
    graph = _chain_graph(scenario, [q_home, q_above, q_deep])
    checker = FeasibilityChecker(scenario)
    return GraspSetting(scenario, graph, 0, np.zeros(2), np.ones(2), checker), plant


def test_a_beam_break_halts_the_final_move_within_one_control_period():
    scenario = LoadScenario("grasp")
    scenario.objects = {}
    setting, plant = _through_block_setting(scenario)
    replay = {"path": [0, 1], "n_f": 2, "q_final": None}
    block = ObjectPlacement(*BLOCK_XY, 0.0)
    halted = run_grasp_trial(
        setting, Knowledge(), Task("grasp", method="closed-loop", replay=replay), block
    )
    closures = halted["truth"]["closures"]
    assert closures and TARGET in closures[0]["by"]
    stop = halted["halted"]
    # The agent decides every DECISION_PERIOD; the reflex and the watcher sample on the
    # plant's 4 ms steps.
    assert 0.0 <= stop["t"] - closures[0]["t"] <= DECISION_PERIOD + 0.004 + 1e-9
    assert stop["share"] < 1.0  # stopped part-way along the final move
    tips = fingertip_positions(plant, np.array([stop["q"], setting.graph.q[2]]))
    assert tips[0][2] - tips[1][2] > 0.01  # the hand stopped above where it was sent
    # The paper's methods let the move run on through the beam break.
    went_on = run_grasp_trial(
        setting, Knowledge(), Task("grasp", method="baseline", replay=replay), block
    )
    assert went_on["truth"]["closures"] and "halted" not in went_on


def test_the_target_is_refound_where_a_push_moved_it():
    scenario = LoadScenario("grasp")
    scenario.objects = {}
    plant = robot_plant(scenario)
    q_home = np.array(scenario.initial_arm_position)
    q_above = gripper_down_at(plant, [*BLOCK_XY, scenario.table_top_height + 0.18], q_home)
    graph = _chain_graph(scenario, [q_home, q_above])
    task = Task("grasp", replay={"path": [0], "n_f": 1, "q_final": None})
    world = trial_world(
        scenario, graph, Knowledge(), task, {TARGET: ObjectPlacement(*BLOCK_XY, 0.3)}, 1
    )
    workcell, context = world.workcell, world.workcell.GetMyContextFromRoot(world.context)

    def look():
        rgb = workcell.GetOutputPort("camera0.rgb_image").Eval(context).data[..., :3].copy()
        depth = workcell.GetOutputPort("camera0.depth_image").Eval(context).data[..., 0].copy()
        return rgb, depth

    stored = graph.cameras["camera0"].rgb[1]  # node 1 as the build saw it: no block
    rgb, depth = look()
    first = segment(rgb, stored, 1)[0]  # the first look: the change at the node
    colour = colour_of(rgb, first)
    seen = refind_target(rgb, colour, first, gripper_segment(rgb))
    assert (seen & first).sum() > 0.8 * seen.sum() > 0.5 * first.sum()
    centre = TargetView.from_image(seen, depth).centre
    # Unmoved, seen again: it has not moved, and the re-found centre stays put.
    again = refind_target(rgb, colour, seen, gripper_segment(rgb))
    assert target_moved(seen, again, gripper_segment(rgb)) is False
    # Nudged 2.5 cm along the table between two looks: the re-found target is where the
    # change is now, and the servo's goal follows it.
    world.place(TARGET, ObjectPlacement(BLOCK_XY[0] + 0.025, BLOCK_XY[1], 0.3))
    rgb, depth = look()
    hand = gripper_segment(rgb)
    now = refind_target(rgb, colour, seen, hand)
    assert target_moved(seen, now, hand) is False
    moved = TargetView.from_image(now, depth).centre
    truth = TargetView.from_image(segment(rgb, stored, 1)[0], depth).centre  # the change now
    assert np.linalg.norm(moved[:2] - truth[:2]) < 1.0  # px
    assert np.linalg.norm(moved[:2] - centre[:2]) > 2.0
    # Pushed 6 cm: it has left its place, and the agent backs off to try again.
    world.place(TARGET, ObjectPlacement(BLOCK_XY[0] + 0.06, BLOCK_XY[1], 0.3))
    rgb, _ = look()
    hand = gripper_segment(rgb)
    assert target_moved(seen, refind_target(rgb, colour, seen, hand), hand) is True


def test_an_edge_already_tried_is_left_out_of_the_next_choice():
    centres = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [1, 1, 0]])
    fingers = np.array([[1.0, 0, 0]] * 4)
    neighbours = {2: [1, 3]}
    c_t = np.array([3.0, 0, 0])
    best = best_aligned_edge([2], neighbours, centres, fingers, c_t)
    assert best[:2] == (1, 2)
    other = best_aligned_edge([2], neighbours, centres, fingers, c_t, exclude=[(1, 2)])
    assert other is not None and other[:2] == (3, 2)
    assert best_aligned_edge([2], neighbours, centres, fingers, c_t, [(1, 2), (3, 2)]) is None


def _corridor_graph(n_p_arm_near: bool) -> tuple[PpsGraph, TargetView]:
    """Five nodes on 20 x 20 images: home 0; node 1, a short way to n_p whose stored arm
    lies over the target at its depth; node 2, a longer way clear of it; n_p 3 beside the
    target (its arm 2 px off it when ``n_p_arm_near``); n_f 4, its gripper on the target."""
    shape = (5, 20, 20)
    gripper, robot = np.zeros(shape, bool), np.zeros(shape, bool)
    depth = np.full(shape, 2.0, np.float32)
    target = np.zeros(shape[1:], bool)
    target[8:12, 8:12] = True
    robot[1, 6:14, 6:14] = True  # over the target
    robot[2, 0:3, 0:3] = True
    if n_p_arm_near:
        robot[3, 8:12, 14:18] = True
    else:
        robot[3, 0:3, 16:19] = True
    gripper[3, 2:6, 8:12] = True  # above the target
    gripper[4, 6:10, 8:12] = True  # on its top
    for n in range(5):
        depth[n][gripper[n] | robot[n]] = 1.0
    if n_p_arm_near:  # beside the target on the table, at the depth seen there now
        depth[3][robot[3]] = 2.0
    centres = np.array([[2, 2, 1.2], [10, 10, 1.0], [1, 1, 1.3], [10, 4, 1.0], [10, 8, 1.0]])
    fingers = np.array([[0, 4, 0.0]] * 5)  # pointing down the image, towards the target
    percepts = CameraPercepts(
        rgb=np.zeros((*shape, 3), np.uint8),
        gripper=gripper,
        robot=robot,
        swept=None,
        depth=depth,
        hand_centre=centres,
        finger=fingers,
    )
    q = np.zeros((5, 7))
    q[1, 0], q[2, 1], q[3, 0], q[4, 0] = 1.0, 1.5, 2.0, 2.5
    q[2, 0] = 0.5
    pairs = [(0, 1), (1, 3), (0, 2), (2, 3), (3, 4)]
    edges = np.array(sorted(pairs + [(j, i) for i, j in pairs]))
    graph = PpsGraph(q=q, edges=edges, cameras={"camera0": percepts}, info=None)
    target_depth = np.full(shape[1:], 2.0, np.float32)
    target_depth[target] = 1.0
    return graph, TargetView.from_image(target, target_depth)


def test_the_path_to_n_p_keeps_the_arm_off_the_target():
    for near_n_p in (False, True):
        graph, target = _corridor_graph(near_n_p)
        planner = GraspPlanner(graph, "camera0")
        # The paper's cosine method takes the cheaper way, over the target.
        assert planner.plan(0, target, "cosine").path == [0, 1, 3]
        # closed-loop goes round it, and may end at an n_p whose arm lies beside it.
        plan = planner.plan(0, target, "closed-loop")
        assert plan.path == [0, 2, 3] and plan.n_f == 4 and plan.info["clear_path"] is True
        around = near(target.mask, CLEAR_PX)
        met, _ = reach_candidates(
            graph.cameras["camera0"].robot, graph.cameras["camera0"].depth, around, target.depth
        )
        assert (3 in met.tolist()) is near_n_p  # left out of the way, yet it ends the path
    # With no clear way round, it takes the graph's own path and says so.
    graph, target = _corridor_graph(False)
    graph.edges = np.array([e for e in graph.edges if 2 not in e])
    plan = GraspPlanner(graph, "camera0").plan(0, target, "closed-loop")
    assert plan.path == [0, 1, 3] and plan.info["clear_path"] is False
