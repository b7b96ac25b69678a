"""The PPS agent as a Drake system (reach paper §I.C–D, §II.C–I).

Inputs: every camera's colour image and the measured joint angles; nothing else. Outputs:
the commanded arm configuration, which moves along PPS Graph edges by linear interpolation
in joint space, the gripper opening and the ungrasp command, and a status vector
[edges completed, sync points passed, done] by which an experiment follows the trial.

Every edge is traversed forward-back-forward (§II.C): the agent looks at n_i (O_k(n_i, c)),
moves to n_j, back to n_i, looks again (O''_k(n_i, c)), and moves to n_j once more; a Bump
is judged from the two looks at n_i (eq. 8).

Its plan lives in abstract state and is advanced by a periodic update; what it has learned
(``Knowledge``) and its graph are the system's own, read at planning time. Between trials an
experiment calls ``learn`` with the trial's records.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, Context, LeafSystem, State
from pydrake.systems.sensors import ImageRgba8U

from pps_drake.agent.knowledge import Knowledge
from pps_drake.agent.perception import ObjectViews, first_views, persistence_ious, segment, track
from pps_drake.graph.pps_graph import PpsGraph
from pps_drake.learning.events import is_bump
from pps_drake.learning.features import d_vector, edge_features, synchronous_cover
from pps_drake.planning.reach import best_trajectory, candidate_final_edges, shortest_reach

DECISION_PERIOD = 0.02  # s
JOINT_SPEED = 0.5  # rad/s of the fastest joint: the speed at which the graph's videos were made
MIN_MOVE = 0.3  # s
SETTLE = 0.3  # s at the end of every move before the next step


@dataclass
class EdgeRecord:
    """One forward-back-forward traversal as the agent perceived it."""

    edge: int
    i: int
    j: int
    features: list[list[str]]  # B per object (eq. 9), from the look before the move
    d: list[list[float]]  # D per object (eq. 10)
    ious: list[dict[str, float | None]]  # IOU(O, O'') per object and camera
    bumped: list[bool]  # perceived Bump per object (eq. 8)
    t_start: float = 0.0
    t_end: float = 0.0


@dataclass
class Task:
    """What the experimenter asks: ``babble`` (random edges), ``reach`` (the first object
    presented is the target) or ``reach-avoid`` (target presented alone first, then the
    obstacles; the agent waits at a sync point while they are placed)."""

    mode: str = "babble"
    objects: int = 1
    seed: int = 0
    # Babbling along these edges in turn instead of random ones (an experimenter's script).
    edges: tuple[int, ...] = ()


@dataclass
class Memory:
    node: int
    rng: np.random.Generator
    queue: list[tuple] = field(default_factory=list)
    motion: tuple | None = None  # (q_from, q_to, t_start, duration)
    busy_until: float = 0.0
    objects: list[ObjectViews] = field(default_factory=list)
    edge_start: list[ObjectViews] | None = None
    current: EdgeRecord | None = None
    log: list[EdgeRecord] = field(default_factory=list)
    plan: list[int] = field(default_factory=list)
    plan_info: dict = field(default_factory=dict)
    edges_done: int = 0
    syncs: int = 0
    done: bool = False


class PpsAgent(LeafSystem):
    def __init__(self, graph: PpsGraph, knowledge: Knowledge, task: Task):
        super().__init__()
        self.graph = graph
        self.knowledge = knowledge
        self.task = task
        self.cameras = sorted(graph.cameras)
        self._topology = graph.to_networkx()
        self._shape = graph.cameras[self.cameras[0]].rgb.shape[1:3]
        self._moments = all(graph.cameras[c].moments is not None for c in self.cameras)
        self._arm = all(graph.cameras[c].arm_moments is not None for c in self.cameras)
        h, w = self._shape
        self._images = {
            c: self.DeclareAbstractInputPort(
                f"{c}.rgb_image", AbstractValue.Make(ImageRgba8U(w, h))
            )
            for c in self.cameras
        }
        self._position = self.DeclareVectorInputPort("position_measured", 7)
        memory = Memory(node=0, rng=np.random.default_rng(task.seed))
        memory.queue = self._opening_steps()
        self._memory = self.DeclareAbstractState(AbstractValue.Make(memory))
        self.DeclarePeriodicUnrestrictedUpdateEvent(DECISION_PERIOD, 0.0, self._update)
        self.DeclareVectorOutputPort(
            "arm_position",
            7,
            self._calc_arm,
            prerequisites_of_calc={self.all_state_ticket(), self.time_ticket()},
        )
        self.DeclareVectorOutputPort("gripper_opening", 1, lambda c, o: o.SetFromVector([1.0]))
        self.DeclareVectorOutputPort("ungrasp", 1, lambda c, o: o.SetFromVector([0.0]))
        self.DeclareVectorOutputPort(
            "status", 3, self._calc_status, prerequisites_of_calc={self.all_state_ticket()}
        )

    # ----------------------------------------------------------------- access
    def memory(self, context: Context) -> Memory:
        return context.get_abstract_state(self._memory).get_value()

    def _opening_steps(self) -> list[tuple]:
        """Find out where the arm is (proprioception), then look before acting."""
        steps = {
            "babble": [("look", "first")],
            "reach": [("look", "first"), ("plan",)],
            "reach-avoid": [("look", "first"), ("sync",), ("look", "all"), ("plan",)],
        }
        if self.task.mode not in steps:
            raise ValueError(f"unknown task mode {self.task.mode!r}")
        return [("locate",), *steps[self.task.mode]]

    # ----------------------------------------------------------------- outputs
    def _calc_arm(self, context: Context, output: BasicVector) -> None:
        memory = self.memory(context)
        if memory.motion is None:
            output.SetFromVector(self.graph.q[memory.node])
            return
        q0, q1, t0, duration = memory.motion
        s = np.clip((context.get_time() - t0) / duration, 0.0, 1.0)
        output.SetFromVector(q0 + s * (q1 - q0))

    def _calc_status(self, context: Context, output: BasicVector) -> None:
        memory = self.memory(context)
        output.SetFromVector([memory.edges_done, memory.syncs, float(memory.done)])

    # ----------------------------------------------------------------- decisions
    def _update(self, context: Context, state: State) -> None:
        # ``state`` is Drake's copy of the current state: change it in place.
        memory: Memory = state.get_mutable_abstract_state(self._memory).get_value()
        t = context.get_time()
        while t + 1e-9 >= memory.busy_until and not memory.done:
            if not memory.queue:
                if self.task.mode == "babble":
                    self._enqueue_edge(memory, self._random_edge(memory))
                else:
                    memory.done = True
                    break
            step = memory.queue.pop(0)
            if self._do(step, memory, context, t):
                break  # the step takes time (a move) or hands over to the experimenter

    def _do(self, step: tuple, memory: Memory, context: Context, t: float) -> bool:
        kind = step[0]
        if kind == "move":
            q0 = self.graph.q[memory.node]
            q1 = self.graph.q[step[1]]
            duration = max(np.abs(q1 - q0).max() / JOINT_SPEED, MIN_MOVE)
            memory.motion = (q0, q1, t, duration)
            memory.node = step[1]
            memory.busy_until = t + duration + SETTLE
            return True
        if kind == "locate":
            q = self._position.Eval(context)
            memory.node = int(np.argmin(np.linalg.norm(self.graph.q - q, axis=1)))
            return False
        if kind == "look":
            self._look(step[1], memory, context)
            return False
        if kind == "sync":
            memory.syncs += 1
            memory.busy_until = t + DECISION_PERIOD  # the experimenter acts in between
            return True
        if kind == "plan":
            self._plan(memory)
            return False
        if kind == "edge_start":
            self._edge_start(step[1], memory, t)
            return False
        if kind == "edge_judge":
            self._edge_judge(memory)
            return False
        if kind == "edge_end":
            memory.current.t_end = t
            memory.log.append(memory.current)
            memory.current = None
            memory.edges_done += 1
            return False
        raise ValueError(f"unknown step {step!r}")

    def _random_edge(self, memory: Memory) -> int:
        if self.task.edges:
            return self.task.edges[memory.edges_done % len(self.task.edges)]
        out = self.graph.out_edges(memory.node)
        return int(out[memory.rng.integers(len(out))])

    def _enqueue_edge(self, memory: Memory, e: int) -> None:
        i, j = (int(v) for v in self.graph.edges[e])
        memory.queue += [
            ("look", "O"),
            ("edge_start", e),
            ("move", j),
            ("move", i),
            ("look", "O''"),
            ("edge_judge",),
            ("move", j),
            ("edge_end",),
        ]

    # ----------------------------------------------------------------- perception
    def _look(self, tag: str, memory: Memory, context: Context) -> None:
        """Segments the foreground objects at the current node and follows their identity."""
        count = 1 if tag == "first" and self.task.mode == "reach-avoid" else self.task.objects
        # At the first look the objects are the largest components; afterwards every
        # component is a candidate, so that a small object is still followed when the arm's
        # own edges flicker into larger specks of change.
        limit = count if not memory.objects else None
        found = {}
        for c in self.cameras:
            image = self._images[c].Eval(context).data[..., :3]
            found[c] = segment(image, self.graph.cameras[c].rgb[memory.node], limit)
        if not memory.objects:
            memory.objects = first_views(found, count, self._shape)
        else:
            previous = memory.objects + [{} for _ in range(count - len(memory.objects))]
            # Back at n_i for O'' the arm stands as it did for O, so an object unseen in a
            # camera then cannot have come into view by the arm's moving away.
            memory.objects = track(previous, found, self._shape, appear=tag != "O''")

    def _features(self, e: int, views: ObjectViews, cameras=None) -> frozenset[str]:
        """The feature set of edge e and an object: B (eq. 9), synchronous contact and the
        arm's contact (learning.features.edge_features)."""
        cameras = cameras or self.cameras
        swept = {c: self.graph.cameras[c].swept[e] for c in cameras}
        moments = arm = None
        if self._moments:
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
            features=[sorted(self._features(e, views)) for views in memory.objects],
            d=[d_vector(swept, views, self.cameras).tolist() for views in memory.objects],
            ious=[],
            bumped=[],
            t_start=t,
        )

    def _edge_judge(self, memory: Memory) -> None:
        record = memory.current
        for before, after in zip(memory.edge_start, memory.objects, strict=True):
            ious = persistence_ious(before, after)
            record.ious.append(ious)
            record.bumped.append(bool(is_bump(ious, self.knowledge.thresholds)))

    # ----------------------------------------------------------------- planning
    def _plan(self, memory: Memory) -> None:
        """Chooses the reach trajectory from the current node (§II.F, eqs. 12–15)."""
        target, obstacles = memory.objects[0], memory.objects[1:]
        features = [self._features(e, target) for e in range(self.graph.num_edges)]
        final = candidate_final_edges(features, self.knowledge.bump_table)
        cover = self._cover(final, target, features)
        model = self.knowledge.naive_bayes
        if self.task.mode == "reach-avoid" and model is not None:
            p_target = self._p_bump(target, model, features)
            p_obstacles = [self._p_bump(views, model) for views in obstacles]
            trajectory, p = best_trajectory(
                self._topology,
                memory.node,
                final,
                self.graph.edges,
                p_target,
                p_obstacles,
                cover,
            )
            memory.plan_info = {"p_both": p}
        else:
            trajectory = shortest_reach(self._topology, memory.node, final, self.graph.edges)
        last = trajectory[-1] if trajectory else None
        memory.plan = trajectory
        memory.plan_info = {
            **memory.plan_info,
            "candidates": len(final),
            "final_features": sorted(features[last]) if last is not None else None,
            "final_cover": cover[last] if cover is not None and last is not None else None,
            "p_bump_given_b": self.knowledge.bump_table.p_bump_given_b(features[last])
            if last is not None
            else None,
        }
        for e in trajectory:
            self._enqueue_edge(memory, e)

    def _cover(self, edges, views: ObjectViews, features) -> dict[int, float] | None:
        """The synchronous cover of the object by each of ``edges`` over the cameras of its
        B (learning.features.synchronous_cover); None for a graph without moments."""
        if not self._moments:
            return None
        return {
            e: synchronous_cover(
                {c: self.graph.cameras[c].moments[e] for c in self.cameras if c in features[e]},
                views,
            )
            for e in edges
        }

    def _p_bump(self, views: ObjectViews, model, features=None) -> np.ndarray:
        """P(Bump | D) for every edge and one object (eq. 11), with each edge's prior
        P(Bump) taken from the P(Bump | B) table for its feature set B (§II.G).
        ``features``: the edges' feature sets for this object over the graph's cameras,
        when the caller has them already."""
        cameras = self.knowledge.cameras or self.cameras
        if features is None or set(cameras) != set(self.cameras):
            features = [self._features(e, views, cameras) for e in range(self.graph.num_edges)]
        table = self.knowledge.bump_table
        rows = [
            d_vector({c: self.graph.cameras[c].swept[e] for c in cameras}, views, cameras)
            for e in range(self.graph.num_edges)
        ]
        priors = [table.prior(b) for b in features]
        return model.p_bump(np.array(rows), np.array(priors, dtype=float))
