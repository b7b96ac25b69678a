"""Reaching and reaching while avoiding (reach paper §II.F-I, eqs. 12-15): the plan from
what the agent has learned and sees, queued as edges to traverse (babbling's, ``babble``).
Its one step of its own: ``Plan``. Mixed into ``PpsAgent``."""

from __future__ import annotations

import functools
from dataclasses import dataclass

from pps_drake.agent.state import Memory
from pps_drake.agent.steps import Step
from pps_drake.learning.edge_index import EdgeIndex
from pps_drake.learning.features import features_without
from pps_drake.planning.reach_avoid import plan_reach


@dataclass(frozen=True)
class ReachStep(Step):
    """A step of reaching (module docstring)."""


@dataclass(frozen=True)
class Plan(ReachStep):
    """Choose the reach trajectory from the current node and queue its edges."""


class Reaching:
    """The reaching behaviour of ``PpsAgent`` (module docstring)."""

    def _reach_step(self, step: ReachStep, memory: Memory) -> bool:
        """Carries out a reaching step; none takes time."""
        match step:
            case Plan():
                self._plan(memory)
            case _:
                raise ValueError(f"unknown step {step!r}")
        return False

    @functools.cached_property
    def _topology(self):
        """The graph as networkx, for the reach planner."""
        return self.graph.to_networkx()

    def _plan(self, memory: Memory) -> None:
        """Chooses the reach trajectory from the current node (§II.F, eqs. 12–15;
        ``planning.reach_avoid.plan_reach``)."""
        index = EdgeIndex.of(self.graph)
        if not (self._moments and memory.task.synchronous):  # none, or the task turned them off
            index = index.without_moments()
        # P(Bump | B) over the feature sets this graph gives its edges.
        table = memory.knowledge.bump_table.projected(
            features_without(index.moments is not None, index.arm is not None)
        )
        plan = plan_reach(
            index,
            self._topology,
            self.graph.edges,
            memory.node,
            memory.objects,
            table,
            memory.knowledge.naive_bayes,
            memory.knowledge.cameras or self.cameras,
            avoid=memory.task.mode == "reach-avoid",
        )
        memory.plan = plan.trajectory
        memory.plan_info = {**memory.plan_info, **plan.info}
        for e in plan.trajectory:
            self._enqueue_edge(memory, e)
