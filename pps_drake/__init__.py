"""pps_drake: the Peri-Personal Space Graph of Juett & Kuipers, simulated in Drake.

The names below are the library as docs/python.md uses it; each is imported from its module
the first time it is asked for (``pps_drake.MakeWorkcell``, ``from pps_drake import
load_graph``), so that ``import pps_drake`` itself stays light and loads no Drake.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from pps_drake.processes import drake_log_level_of_parent, end_with_parent, quiet_interrupts

__version__ = "0.1.0"

# Public name -> the module that defines it.
_EXPORTS = {
    # The workcell (docs/python.md, "The workcell").
    "Scenario": "pps_drake.workcell.scenario",
    "ObjectPlacement": "pps_drake.workcell.scenario",
    "LoadScenario": "pps_drake.workcell.scenario",
    "MakeWorkcell": "pps_drake.workcell.workcell",
    "FixDefaultCommands": "pps_drake.workcell.workcell",
    # The PPS Graph and planning a reach.
    "PpsGraph": "pps_drake.graph.pps_graph",
    "load_graph": "pps_drake.graph.store",
    "Knowledge": "pps_drake.agent.knowledge",
    "load_knowledge": "pps_drake.agent.knowledge",
    "save_knowledge": "pps_drake.agent.knowledge",
    "segment": "pps_drake.agent.perception",
    "EdgeIndex": "pps_drake.learning.edge_index",
    "plan_reach": "pps_drake.planning.reach_avoid",
    # Trials with the agent in the loop.
    "Task": "pps_drake.agent.state",
    "setting_for": "pps_drake.experiments.common",
    "run_edges": "pps_drake.experiments.common",
    "trial_world": "pps_drake.experiments.world",
    "grasp_setting": "pps_drake.experiments.grasp_trial",
    "grasp_placement": "pps_drake.experiments.grasp_trial",
    "run_grasp_trial": "pps_drake.experiments.grasp_trial",
    # Results.
    "wilson_interval": "pps_drake.experiments.results",
}

__all__ = [  # the names of _EXPORTS, and these two
    "__version__",
    "end_with_parent",
    "Scenario",
    "ObjectPlacement",
    "LoadScenario",
    "MakeWorkcell",
    "FixDefaultCommands",
    "PpsGraph",
    "load_graph",
    "Knowledge",
    "load_knowledge",
    "save_knowledge",
    "segment",
    "EdgeIndex",
    "plan_reach",
    "Task",
    "setting_for",
    "run_edges",
    "trial_world",
    "grasp_setting",
    "grasp_placement",
    "run_grasp_trial",
    "wilson_interval",
]

if TYPE_CHECKING:  # for type checkers and editors; at run time ``__getattr__`` imports
    from pps_drake.agent.knowledge import Knowledge, load_knowledge, save_knowledge
    from pps_drake.agent.perception import segment
    from pps_drake.agent.state import Task
    from pps_drake.experiments.common import run_edges, setting_for
    from pps_drake.experiments.grasp_trial import grasp_placement, grasp_setting, run_grasp_trial
    from pps_drake.experiments.results import wilson_interval
    from pps_drake.experiments.world import trial_world
    from pps_drake.graph.pps_graph import PpsGraph
    from pps_drake.graph.store import load_graph
    from pps_drake.learning.edge_index import EdgeIndex
    from pps_drake.planning.reach_avoid import plan_reach
    from pps_drake.workcell.scenario import LoadScenario, ObjectPlacement, Scenario
    from pps_drake.workcell.workcell import FixDefaultCommands, MakeWorkcell


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'pps_drake' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # imported once
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})


# A worker process (graph builds, parallel trials) imports the package first: from then on
# it ends when its parent does, however the parent ended, and a Ctrl-C ends it quietly
# until it is ready for work (``processes.started``).
if end_with_parent():
    quiet_interrupts()
    drake_log_level_of_parent()
