"""The agent is sealed off from the experimenter's knowledge: real trials run with the
graph's scenario (camera poses, fields of view, object placements) made to fail the test
when anything reads it on the agent's side."""

import dataclasses

import numpy as np
import pytest
from helpers import gripper_down_at, robot_plant

from pps_drake.agent.knowledge import Knowledge
from pps_drake.agent.state import Task
from pps_drake.experiments.common import run_edges, setting_for
from pps_drake.experiments.grasp_trial import GraspSetting, run_grasp_trial
from pps_drake.experiments.world import trial_world
from pps_drake.graph.store import load_graph
from pps_drake.workcell.collision import FeasibilityChecker
from pps_drake.workcell.experimenter import fingertip_positions
from pps_drake.workcell.scenario import LoadScenario, ObjectPlacement


class ExperimenterOnly:
    """Stands in for a graph's GraphInfo: reading any of it fails."""

    def __getattr__(self, name):
        raise AssertionError(f"the agent's side read the graph's experimenter-only info.{name}")


def _trapped(graph):
    return dataclasses.replace(graph, info=ExperimenterOnly())


def test_the_trap_springs_when_read():
    with pytest.raises(AssertionError, match="scenario_yaml"):
        _ = ExperimenterOnly().scenario_yaml


def test_a_real_babble_trial_never_reads_the_scenario(learning_graph_file):
    graph = load_graph(learning_graph_file)
    setting = setting_for(graph)  # the experimenter's side: scenario, placements
    tips = fingertip_positions(robot_plant(setting.scenario), graph.q)
    middle = (tips[4] + tips[5]) / 2
    block = ObjectPlacement(x=float(middle[0]), y=float(middle[1]), yaw=0.3)
    knowledge = Knowledge(thresholds={c: 0.8 for c in graph.cameras}, cameras=sorted(graph.cameras))
    task = Task("babble", 1, edges=(graph.edge_index(0, 1), graph.edge_index(4, 5)))
    world = trial_world(
        setting.scenario, _trapped(graph), knowledge, task, {"blue_tall_block": block}, 0
    )
    far, hit = run_edges(world, 2)
    assert hit["perceived_bump"] == [True] and far["perceived_bump"] == [False]
    assert world.agent.graph.info is None  # the agent holds no scenario at all


def test_a_real_grasp_trial_never_reads_the_scenario():
    from test_grasp_agent import BLOCK_XY, _chain_graph

    scenario = LoadScenario("grasp")
    scenario.objects = {}
    q_home = np.array(scenario.initial_arm_position)
    aside = [BLOCK_XY[0], BLOCK_XY[1] + 0.2, scenario.table_top_height + 0.05]
    q_aside = gripper_down_at(robot_plant(scenario), aside, q_home)
    graph = _trapped(_chain_graph(scenario, [q_home, q_aside]))
    setting = GraspSetting(
        scenario, graph, 0, np.zeros(2), np.ones(2), FeasibilityChecker(scenario)
    )
    task = Task("grasp", opening=1.0, replay={"path": [0], "n_f": 1, "q_final": None})
    record = run_grasp_trial(setting, Knowledge(), task, ObjectPlacement(*BLOCK_XY, 0.0))
    assert record["target_pixels"] > 0 and record["end_iou"] > 0.8


@pytest.mark.slow
def test_the_grasp_planners_never_read_the_scenario():
    """closed-loop, cosine-jacobian and wrist plan for real (eqs. 1-4, the servo's looks, the
    wrist's sweep) on a graph of rendered percepts whose experimenter-only info is trapped."""
    from test_grasp_servo import _local_graph

    from pps_drake.graph.percepts import PerceptRenderer

    scenario = LoadScenario("grasp")
    scenario.objects = {}
    plant = robot_plant(scenario)
    q_home = np.array(scenario.initial_arm_position)
    q_centre = gripper_down_at(plant, [0.75, 0.45, scenario.table_top_height + 0.10], q_home)
    rng = np.random.default_rng(4)
    graph = _local_graph(scenario, plant, PerceptRenderer(scenario), q_centre, rng)
    tips = fingertip_positions(plant, graph.q)
    block = ObjectPlacement(x=float(np.median(tips[:, 0])), y=float(np.median(tips[:, 1])), yaw=0.3)
    home = int(np.argmax(np.linalg.norm(tips[:, :2] - tips[:, :2].mean(axis=0), axis=1)))
    setting = GraspSetting(
        scenario, _trapped(graph), home, np.zeros(2), np.ones(2), FeasibilityChecker(scenario)
    )
    for method in ("closed-loop", "cosine-jacobian", "wrist"):
        task = Task("grasp", method=method, opening=1.0, wrist_offset=np.pi / 2)
        record = run_grasp_trial(setting, Knowledge(), task, block)
        assert record["plan"] is not None and record["plan"]["n_f"] is not None, method
        if method == "cosine-jacobian":
            assert record["plan"]["q_final"] is not None
        else:
            assert record.get("servo"), method  # the servo looked and stepped
