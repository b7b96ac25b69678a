"""Babbling (reach paper §II.C-D): random edges traversed forward-back-forward, the
looks at n_i before and after and at n_j after the third move, and the Bump judged from
them (eq. 8), with the edge's feature set B (eq. 9) and D (eq. 10). Its steps
(``BabbleStep``): the look at the objects (``Look``, which reaching's plans begin with too)
and an edge's record, started, judged after the second and the third move, and ended. Mixed
into ``PpsAgent``: it uses the agent's graph, cameras and image ports."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import Context

from pps_drake.agent.perception import (
    ObjectViews,
    colours_of,
    first_views,
    others,
    persistence_ious,
    segment,
    third_move_ious,
    track,
)
from pps_drake.agent.state import EdgeRecord, Memory, Task
from pps_drake.agent.steps import Move, Step
from pps_drake.learning.events import edge_bump, is_bump
from pps_drake.learning.features import d_vector, edge_features
from pps_drake.perception.masks import ARM_EDGE_PX, near


@dataclass(frozen=True)
class BabbleStep(Step):
    """A step of babbling (module docstring)."""


@dataclass(frozen=True)
class Look(BabbleStep):
    """Segment the foreground objects at the current node and follow their identity:
    ``tag`` "first" (the trial's first look), "all" (reach-avoid's, once the obstacles are
    placed), "O", "O''" or "O'''" (an edge's looks, §II.C)."""

    tag: str


@dataclass(frozen=True)
class EdgeStart(BabbleStep):
    """Start the record of edge ``edge``: B and D from the look O."""

    edge: int


@dataclass(frozen=True)
class EdgeJudge(BabbleStep):
    """Judge the Bump from O and O'' (eq. 8)."""


@dataclass(frozen=True)
class EdgeJudgeThird(BabbleStep):
    """Judge the third move from O'' and O'''."""


@dataclass(frozen=True)
class EdgeEnd(BabbleStep):
    """Close the edge's record and count the edge done."""


class Babbling:
    """The babbling behaviour of ``PpsAgent`` (module docstring)."""

    def _babble_step(self, step: BabbleStep, memory: Memory, context: Context, t: float) -> bool:
        """Carries out a babbling step; none takes time."""
        match step:
            case Look():
                self._look(step.tag, memory, context)
            case EdgeStart():
                self._edge_start(step.edge, memory, t)
            case EdgeJudge():
                self._edge_judge(memory)
            case EdgeJudgeThird():
                self._edge_judge_third(memory)
            case EdgeEnd():
                memory.current.t_end = t
                memory.log.append(memory.current)
                memory.current = None
                memory.edges_done += 1
            case _:
                raise ValueError(f"unknown step {step!r}")
        return False

    def _random_edge(self, memory: Memory) -> int:
        if memory.task.edges:
            return memory.task.edges[memory.edges_done % len(memory.task.edges)]
        # One draw per edge from (seed, edges done): the state holds no random generator.
        out = self.graph.out_edges(memory.node)
        rng = np.random.default_rng([memory.task.seed, memory.edges_done])
        return int(out[rng.integers(len(out))])

    def _enqueue_edge(self, memory: Memory, e: int) -> None:
        i, j = (int(v) for v in self.graph.edges[e])
        memory.queue += [
            Look("O"),
            EdgeStart(e),
            Move(j),
            Move(i),
            Look("O''"),
            EdgeJudge(),
            Move(j),
            Look("O'''"),
            EdgeJudgeThird(),
            EdgeEnd(),
        ]

    def _look(self, tag: str, memory: Memory, context: Context) -> None:
        """Segments the foreground objects at the current node and follows their identity."""
        count = 1 if tag == "first" and memory.task.mode == "reach-avoid" else memory.task.objects
        # At the first look the objects are the largest components; afterwards every
        # component is a candidate, so that a small object is still followed when the arm's
        # own edges flicker into larger specks of change.
        limit = count if not memory.objects else None
        found, images = {}, {}
        for c in self.cameras:
            images[c] = self._images[c].Eval(context).data[..., :3]
            found[c] = segment(images[c], self.graph.cameras[c].rgb[memory.node], limit)
        if not memory.objects:
            memory.objects = first_views(found, count, self._shape)
        else:
            previous = memory.objects + [{} for _ in range(count - len(memory.objects))]
            # Back at n_i for O'' the arm stands as it did for O, so an object unseen in a
            # camera then cannot have come into view by the arm's moving away.
            memory.objects = track(
                previous, found, self._shape, tag != "O''", images, memory.colours
            )
        memory.colours = colours_of(memory.objects, images, memory.colours)

    def _features(self, e: int, views: ObjectViews, task: Task) -> frozenset[str]:
        """The feature set of edge e and an object: B (eq. 9), synchronous contact and the
        arm's contact (learning.features.edge_features)."""
        cameras = self.cameras
        swept = {c: self.graph.cameras[c].swept[e] for c in cameras}
        moments = arm = None
        if self._moments and task.synchronous:
            moments = {c: self.graph.cameras[c].moments[e] for c in cameras}
        if self._arm:
            arm = {c: self.graph.cameras[c].arm_moments[e] for c in cameras}
        return edge_features(swept, moments, views, arm)

    def _edge_start(self, e: int, memory: Memory, t: float) -> None:
        i, j = (int(v) for v in self.graph.edges[e])
        swept = {c: self.graph.cameras[c].swept[e] for c in self.cameras}
        memory.edge_start = [dict(views) for views in memory.objects]
        memory.current = EdgeRecord(
            edge=e,
            i=i,
            j=j,
            features=[sorted(self._features(e, views, memory.task)) for views in memory.objects],
            d=[d_vector(swept, views, self.cameras).tolist() for views in memory.objects],
            ious=[],
            bumped=[],
            t_start=t,
        )

    def _arm_near(self, *nodes: int, px: int = ARM_EDGE_PX) -> ObjectViews:
        """Per camera, the arm's stored segment R(n) at ``nodes`` grown by ``px`` (by
        default its flickering edge, ARM_EDGE_PX)."""
        arm = {}
        for c in self.cameras:
            robot = self.graph.cameras[c].robot
            if robot is not None:
                arm[c] = near(np.logical_or.reduce([robot[n] for n in nodes]), px)
        return arm

    def _covered(
        self, k: int, first: list[ObjectViews], then: list[ObjectViews], arm: ObjectViews
    ) -> ObjectViews:
        """What object k is not judged on: the other objects at either look (the target
        pushed in front of an obstacle that stayed put) and ``arm``."""
        covered = others(first, k, then)
        for c in first[k].keys() & arm.keys():
            covered[c] = covered[c] | arm[c] if c in covered else arm[c]
        return covered

    def _edge_judge(self, memory: Memory) -> None:
        """The Bump of each object from O and O'' at n_i (eq. 8), on its pixels that
        neither another object nor the arm's edge at n_i (which flickers with image noise
        where an object shows beside it) covers."""
        record = memory.current
        arm = self._arm_near(record.i)
        pairs = zip(memory.edge_start, memory.objects, strict=True)
        for k, (before, after) in enumerate(pairs):
            ious = persistence_ious(
                before, after, self._covered(k, memory.edge_start, memory.objects, arm)
            )
            record.ious.append(ious)
            record.bumped.append(bool(is_bump(ious, memory.knowledge.thresholds)))
        memory.edge_judged = [dict(views) for views in memory.objects]

    def _edge_judge_third(self, memory: Memory) -> None:
        """The third move (forward to n_j again), which O'' does not see (§II.C): an object
        whose silhouette at O''' differs from the one at O'' beyond the threshold (eq. 8), on
        the pixels the arm leaves free at both n_i and n_j, was bumped on this edge too."""
        record = memory.current
        arm = self._arm_near(record.i, record.j)
        against = self._arm_near(record.j, px=2 * ARM_EDGE_PX)
        pairs = zip(memory.edge_judged, memory.objects, strict=True)
        for k, (judged, after) in enumerate(pairs):
            covered = self._covered(k, memory.edge_judged, memory.objects, arm)
            ious = third_move_ious(judged, after, covered, against)
            record.ious_after.append(ious)
            record.bumped[k] = edge_bump(record.ious[k], ious, memory.knowledge.thresholds)
