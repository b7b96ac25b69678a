"""One workcell per process: a trial in a world that has already run another gives the same
record, number for number, as the same trial in a newly built world."""

import json
from pathlib import Path

import pytest
from test_grasp_agent import BLOCK_XY

from pps_drake.agent.knowledge import Knowledge, load_knowledge
from pps_drake.agent.state import Task
from pps_drake.experiments import babble, reach_avoid
from pps_drake.experiments.common import setting_for
from pps_drake.experiments.grasp_trial import run_grasp_trial
from pps_drake.experiments.world import _reused, drop_trial_world
from pps_drake.graph.store import load_graph
from pps_drake.workcell.scenario import LoadScenario, ObjectPlacement

# An agent after a practice and Experiment 4 in the reach scenario (thresholds, P(Bump | B)
# and Naive Bayes), as the seed-51 run of both papers (drake 1.51) left it.
AGENT = Path(__file__).parent / "data/reach_agent.json"


def _used_and_new(first, second) -> tuple[str, str]:
    """``second()``'s record run after ``first()`` in one world, and alone in a new one."""
    drop_trial_world()
    first()
    world = _reused["world"]
    used = second()
    assert _reused["world"] is world  # the same diagram ran both trials
    drop_trial_world()
    new = second()
    drop_trial_world()
    return json.dumps(used, sort_keys=True), json.dumps(new, sort_keys=True)


@pytest.fixture(scope="module")
def graph(learning_graph_file):
    return load_graph(learning_graph_file)


@pytest.mark.slow  # two babble worlds, about 11 s
def test_a_babble_edge_in_a_used_world_is_as_in_a_new_one(graph):
    setting = setting_for(graph)
    knowledge = Knowledge(cameras=sorted(graph.cameras))
    first = babble.trial(setting, graph, knowledge, 3, 0, "blue_tall_block", None)
    used, new = _used_and_new(
        lambda: babble.trial(setting, graph, knowledge, 3, 5, "red_block", None),
        lambda: babble.trial(setting, graph, knowledge, 3, 1, "blue_tall_block", first),
    )
    assert used == new


@pytest.mark.slow  # two reach-avoid trials, each twice
def test_a_reach_avoid_trial_in_a_used_world_is_as_in_a_new_one(graph):
    setting = setting_for(graph)
    knowledge = load_knowledge(AGENT)
    envs = reach_avoid.environments(setting, 2, 9)
    used, new = _used_and_new(
        lambda: reach_avoid.trial(setting, graph, knowledge, envs[0], 0, 0),
        lambda: reach_avoid.trial(setting, graph, knowledge, envs[1], 1, 1),
    )
    assert used == new
    assert len(json.loads(used)["edges"]) >= 1  # the agent planned and moved


@pytest.mark.slow  # three grasp trials in the RGB-D workcell: over a minute on 2 cores
def test_a_grasp_trial_in_a_used_world_is_as_in_a_new_one():
    from test_grasp_agent import down_at_block_setting

    setting = down_at_block_setting(LoadScenario("grasp"))
    task = Task("grasp", opening=1.0, replay={"path": [0, 1], "n_f": 2, "q_final": None})
    used, new = _used_and_new(
        # The first trial grasps and drops the block; the second finds it standing again.
        lambda: run_grasp_trial(setting, Knowledge(), task, ObjectPlacement(*BLOCK_XY, 0.0)),
        lambda: run_grasp_trial(setting, Knowledge(), task, ObjectPlacement(*BLOCK_XY, 0.4)),
    )
    assert used == new


def test_a_trial_whose_simulation_diverges_runs_again_at_a_finer_plant_step(graph):
    """A real divergence (a block's pose turned non-finite, which Drake's SceneGraph refuses)
    at the scenario's plant step makes the trial run again from its start at half the step,
    and its record says so; any other error passes on."""
    import numpy as np
    from pydrake.math import RigidTransform

    from pps_drake.experiments.world import resimulated_if_diverged, trial_world

    setting = setting_for(graph)
    name = sorted(setting.scenario.objects)[0]
    coarse = setting.scenario.plant_config.time_step
    steps = []

    @resimulated_if_diverged
    def trial() -> dict:
        world = trial_world(
            setting.scenario, graph, Knowledge(), Task("babble", 1), {name: None}, setting.home
        )
        step = world.scenario.plant_config.time_step
        steps.append(step)
        world.place(name, ObjectPlacement(x=0.7, y=0.3))
        if step == coarse:  # only the coarse world meets the fault
            world.set_pose(name, RigidTransform([np.nan, 0.3, 0.8]))
        world.simulator.Initialize()
        world.advance(0.05)
        return {"pose": world.poses()[name].translation().tolist()}

    record = trial()
    assert steps == [coarse, coarse / 2]
    assert record["plant_step"] == coarse / 2 and np.all(np.isfinite(record["pose"]))

    @resimulated_if_diverged
    def broken() -> dict:
        raise RuntimeError("the agent made no progress")

    with pytest.raises(RuntimeError, match="no progress"):
        broken()
    drop_trial_world()
