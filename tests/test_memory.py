"""A dropped workcell, and a dropped trial with the agent in it, leave memory (weak-reference
sentinels, as Drake's own leak tests use): the soak's memory stays flat only if they do."""

import gc
import weakref

import pytest

from pps_drake.workcell.scenario import LoadScenario
from pps_drake.workcell.workcell import MakeWorkcell


def _freed(make) -> list[str]:
    """Builds with ``make`` (which returns the objects to watch), drops them, collects, and
    returns the names of the ones still alive."""
    sentinels = {name: weakref.ref(obj) for name, obj in make().items()}
    gc.collect()
    return [name for name, ref in sentinels.items() if ref() is not None]


@pytest.mark.parametrize("name", ["reach", "grasp"])
def test_a_dropped_workcell_is_freed(name):
    scenario = LoadScenario(name)

    def make():
        workcell = MakeWorkcell(scenario)
        context = workcell.CreateDefaultContext()
        camera = next(iter(scenario.cameras))
        workcell.GetOutputPort(f"{camera}.rgb_image").Eval(context)  # a render, noise included
        watched = {"workcell": workcell}
        for system in workcell.GetSystems():
            if type(system).__module__.startswith("pps_drake"):
                watched[system.get_name()] = system
        assert {"palmar_reflex", "break_beam", f"{camera}_noise"} <= set(watched)
        return watched

    assert _freed(make) == []


def test_a_dropped_trial_with_the_agent_is_freed(learning_graph_file):
    from pps_drake.agent.knowledge import Knowledge
    from pps_drake.agent.state import Task
    from pps_drake.experiments.common import run_edges, setting_for
    from pps_drake.experiments.world import TrialWorld
    from pps_drake.graph.store import load_graph

    graph = load_graph(learning_graph_file)
    setting = setting_for(graph)

    def make():
        knowledge = Knowledge(cameras=sorted(graph.cameras))
        world = TrialWorld(setting.scenario, graph)
        world.start(knowledge, Task("babble", 1), {"blue_tall_block": None}, 0)
        assert len(run_edges(world, 1)) == 1
        return {"world": world, "diagram": world.diagram, "agent": world.agent}

    assert _freed(make) == []
