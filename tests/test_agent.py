"""The PPS agent in the loop: a real simulated collision is noticed as a Bump."""

from pathlib import Path

import numpy as np
import pytest

from pps_drake.agent.knowledge import Knowledge
from pps_drake.agent.state import Task
from pps_drake.experiments.common import run_edges, setting_for
from pps_drake.experiments.world import trial_world
from pps_drake.graph.store import load_graph
from pps_drake.workcell.experimenter import fingertip_positions, robot_plant
from pps_drake.workcell.scenario import ObjectPlacement


@pytest.fixture(scope="module")
def graph(learning_graph_file):
    return load_graph(learning_graph_file)


def _edge(graph, i, j):
    return graph.edge_index(i, j)


def test_agent_notices_the_bump_of_a_real_collision(graph):
    setting = setting_for(graph)
    tips = fingertip_positions(robot_plant(setting.scenario), graph.q)
    # The block stands on the midpoint of the swept path n_5 -> n_6; n_1 -> n_2 passes far
    # from it.
    middle = (tips[4] + tips[5]) / 2
    block = ObjectPlacement(x=float(middle[0]), y=float(middle[1]), yaw=0.3)
    thresholds = {c: 0.8 for c in graph.cameras}
    knowledge = Knowledge(thresholds=thresholds, cameras=sorted(graph.cameras))
    task = Task("babble", 1, edges=(_edge(graph, 0, 1), _edge(graph, 1, 4), _edge(graph, 4, 5)))
    world = trial_world(setting.scenario, graph, knowledge, task, {"blue_tall_block": block}, 0)
    edges = run_edges(world, 3)
    far, _, hit = edges
    assert (hit["i"], hit["j"]) == (4, 5)
    assert hit["moved"] == [True]  # ground truth: the plant moved the block
    assert hit["perceived_bump"] == [True]
    assert min(v for v in hit["ious"][0].values() if v is not None) < 0.5
    assert len(hit["features"][0]) >= 2  # the swept region met the block in several views
    assert far["moved"] == [False] and far["perceived_bump"] == [False]
    assert all(v is None or v > 0.8 for v in far["ious"][0].values())


# A placement of a development reach (seed 1) beside the arm at the home node, n_1: moving
# n_1 -> n_5 and back left the block where it stood, yet its silhouette in camera1, beside
# the arm's flickering edge, kept an IOU of 0.43, a Bump by the thresholds the agent learned
# there (0.86, 0.92, 0.97).
BESIDE_THE_ARM = ObjectPlacement(
    x=0.5426093803618429, y=0.17804437654629252, yaw=1.5671353216150035
)
LEARNED = {"camera0": 0.86, "camera1": 0.92, "camera2": 0.97}


def test_an_object_beside_the_arm_is_judged_on_its_pixels_clear_of_it(graph):
    setting = setting_for(graph)
    knowledge = Knowledge(thresholds=LEARNED, cameras=sorted(graph.cameras))
    task = Task("babble", 1, edges=(_edge(graph, 0, 4),))
    objects = {"blue_tall_block": BESIDE_THE_ARM}
    world = trial_world(setting.scenario, graph, knowledge, task, objects, 0)
    (edge,) = run_edges(world, 1)
    assert edge["moved"] == [False]  # ground truth: it stood still
    assert edge["perceived_bump"] == [False]
    assert all(v is None or v >= LEARNED[c] for c, v in edge["ious"][0].items())


def _inputs(agent) -> list[str]:
    return sorted(agent.get_input_port(i).get_name() for i in range(agent.num_input_ports()))


def test_agent_inputs_are_images_and_joint_angles_only(graph):
    from pps_drake.agent.system import PpsAgent

    agent = PpsAgent(graph, Knowledge(), Task())
    assert _inputs(agent) == sorted(
        [f"{c}.rgb_image" for c in graph.cameras] + ["position_measured"]
    )


def test_the_agents_plan_is_typed_steps_and_its_status_has_names(graph):
    """Each behaviour's steps are its own type, which the System dispatches on; a step of no
    behaviour is refused; the status port is as wide as ``Status`` names it."""
    from pps_drake.agent.babble import BabbleStep, Look
    from pps_drake.agent.grasp import GraspStep, LookTarget
    from pps_drake.agent.reach import Plan, ReachStep
    from pps_drake.agent.servo import Servo, ServoStep
    from pps_drake.agent.state import Status
    from pps_drake.agent.steps import Locate, Step
    from pps_drake.agent.system import PpsAgent

    agent = PpsAgent(graph, Knowledge(), Task("reach"))
    context = agent.CreateDefaultContext()
    assert agent.memory(context).queue == [Locate(), Look("first"), Plan()]
    assert isinstance(Look("O"), BabbleStep) and isinstance(Plan(), ReachStep)
    assert isinstance(LookTarget(), GraspStep) and isinstance(Servo(15, 0), ServoStep)
    with pytest.raises(ValueError, match="unknown step"):
        agent._do(Step(), agent.memory(context), context, 0.0)
    status = Status.of(agent.GetOutputPort("status").Eval(context))
    assert status == Status(edges_done=0.0, syncs=0.0, done=0.0)
    assert agent.GetOutputPort("status").size() == len(Status._fields)


def test_a_grasp_agent_adds_depth_and_the_fingers_feel_only():
    from test_grasp_agent import _chain_graph

    from pps_drake.agent.system import PpsAgent
    from pps_drake.workcell.scenario import LoadScenario

    scenario = LoadScenario("grasp")
    q_home = np.array(scenario.initial_arm_position)
    graph = _chain_graph(scenario, [q_home, q_home + 0.1])
    agent = PpsAgent(graph, Knowledge(), Task("grasp"))
    expected = ["camera0.rgb_image", "camera0.depth_image", "position_measured"]
    assert _inputs(agent) == sorted([*expected, "gripper_state"])


# Development seed 1, Experiment 5, environment 1 with the agent as its Experiment 4 left it:
# the target (the yellow cylinder) is bumped on the final edge and comes to rest against the
# obstacle (the red block), which stays put. In camera1 the two make one component; split by
# nearness to their last silhouettes, the cylinder's top went to the block, whose IOU fell
# to 0.65 (its threshold there 0.91): an avoid the agent missed. Split by their colours at
# the look before, each keeps its own pixels.
DEV_AGENT = Path(__file__).parent / "data/reach_agent_dev_seed1.json"


# Environment 2 of the same run: on the way the arm hides the obstacle (the yellow cylinder)
# from camera0, and the target's component then holds the arm's grey edge too; given to the
# obstacle by its colour's being nearer than the blue target's, it made the obstacle seem to
# have moved. Only pixels of an object's own colour go by colour.
# Development seed 2, environment 19: the target (the blue block) is pushed in front of the
# small obstacle (the green cube) in camera0; the block's shaded edge, of neither colour,
# went by nearness to the last silhouettes to the cube (IOU 0.52). It goes with the pixels
# of the block's colour beside it.
DEV_AGENT_2 = Path(__file__).parent / "data/reach_agent_dev_seed2.json"


@pytest.mark.slow
@pytest.mark.parametrize(
    "seed, env, role, names",
    [
        (1, 1, 1, ("yellow_cylinder", "red_block")),
        (1, 2, 1, ("blue_tall_block", "yellow_cylinder")),
        (2, 19, 0, ("blue_tall_block", "green_cube")),
    ],
)
def test_a_target_pushed_against_an_obstacle_that_stayed_put_leaves_it_unbumped(
    graph, seed, env, role, names
):
    from pps_drake.agent.knowledge import load_knowledge
    from pps_drake.experiments.reach_avoid import environments, trial
    from pps_drake.workcell.scenario import LoadScenario

    setting = setting_for(graph, LoadScenario("reach"))  # the experiment's objects
    knowledge = load_knowledge({1: DEV_AGENT, 2: DEV_AGENT_2}[seed])
    environment = environments(setting, 25, seed)[env]
    record = trial(setting, graph, knowledge, environment, env, role)
    assert (record["target"], record["obstacle"]) == names
    assert record["ground_truth"] == {"reach": True, "avoid": True, "both": True}
    final = record["edges"][-1]
    assert final["moved"] == [True, False]  # the target moved, the obstacle did not
    assert record["perceived"]["avoid"] is True
    ious = final["ious"][1]
    assert all(v is None or v >= knowledge.thresholds[c] for c, v in ious.items())


# Development seed 2, Experiment 5, environment 8 with the agent as its Experiment 4 left it:
# the final edge's first move tips the target (the blue block) over, and its third move,
# forward to n_j again after the look O'' at n_i, knocks the obstacle (the yellow cylinder)
# down. O'' saw the obstacle where it stood (IOU 1.0 in every camera); only the look after
# the third move, on the pixels the arm leaves free at both nodes, sees that it moved.
@pytest.mark.slow
def test_an_obstacle_knocked_by_the_third_move_is_perceived_bumped(graph):
    from pps_drake.agent.knowledge import load_knowledge
    from pps_drake.experiments.reach_avoid import environments, trial
    from pps_drake.workcell.scenario import LoadScenario

    setting = setting_for(graph, LoadScenario("reach"))
    knowledge = load_knowledge(DEV_AGENT_2)
    record = trial(setting, graph, knowledge, environments(setting, 25, 2)[8], 8, 1)
    assert (record["target"], record["obstacle"]) == ("blue_tall_block", "yellow_cylinder")
    assert record["ground_truth"]["avoid"] is False
    final = record["edges"][-1]
    assert final["moved"] == [True, True]
    judged = final["ious"][1]  # at O'': no change seen
    assert all(v is None or v >= knowledge.thresholds[c] for c, v in judged.items())
    after = final["ious_after"][1]
    assert any(v is not None and v < knowledge.thresholds[c] for c, v in after.items())
    assert record["perceived"]["avoid"] is False
