"""The PPS agent as a Drake system (reach paper §I.C–D, §II.C–I).

Inputs: every camera's colour image and the measured joint angles; with a graph of RGB-D
percepts (the grasp paper) also the depth image and the gripper's state, its measured
opening and whether its reflex holds it closed (the hand's proprioception); nothing else.
Outputs: the commanded arm configuration, which moves along PPS Graph edges by linear
interpolation in joint space, the gripper opening and the ungrasp command, and a status
vector [edges completed, sync points passed, done] by which an experiment follows the trial.

Grasp trials (``Task.mode == "grasp"``, grasp paper §IV–VI) move along the planned path
once (no forward-back-forward), with the gripper at ``Task.opening``: look at the target
from the start node (twice), plan (``agent.grasping``), go to n_p and make the final move (for
``cosine-servo`` a closed loop of looks and small steps, ``_servo``), retreat to n_p and
look whether the object followed the hand in the reflex's grip, let go (``ungrasp``) if it
did or the hand has closed, go back along the path and look at the target again.

Every edge is traversed forward-back-forward (§II.C): the agent looks at n_i (O_k(n_i, c)),
moves to n_j, back to n_i, looks again (O''_k(n_i, c)), and moves to n_j once more; a Bump
is judged from the two looks at n_i (eq. 8).

Its plan lives in abstract state (``Memory``) and is advanced by a periodic update. The
graph is the system's own; the trial's ``Task`` and what the agent has learned so far
(``Knowledge``, read at planning time) come with the state, so that one agent in one
workcell runs trial after trial: ``start`` sets a context up for the next one. Between
trials an experiment learns from the trial's records into the ``Knowledge`` it passes next.
"""

from __future__ import annotations

import copy
import functools
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, Context, LeafSystem, State
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from pps_drake.agent.grasping import (
    REAIM_SHARE,
    RETRIES,
    SERVO_ASTRAY,
    SERVO_CLOSED_BY,
    SERVO_DONE,
    SERVO_STALL,
    SERVO_STANDOFF,
    SERVO_STEPS,
    SERVOING,
    TARGET_SEARCH_PX,
    WRIST_SWEEP,
    GraspPlanner,
    TargetView,
    followed_hand,
    in_hand,
    object_after_move,
    refind_target,
    retreat_index,
    target_moved,
)
from pps_drake.agent.knowledge import Knowledge
from pps_drake.agent.perception import (
    CHANGE_THRESHOLD,
    MIN_OBJECT_AREA,
    ObjectViews,
    first_views,
    others,
    persistence_ious,
    segment,
    track,
)
from pps_drake.graph.pps_graph import PpsGraph
from pps_drake.learning.approach import ApproachModel
from pps_drake.learning.edge_index import EdgeIndex
from pps_drake.learning.events import is_bump
from pps_drake.learning.features import d_vector, edge_features, features_without
from pps_drake.perception.masks import (
    ARM_EDGE_PX,
    clear_of,
    colour_of,
    connected_components,
    gripper_segment,
    iou,
    near,
)
from pps_drake.planning.grasp import scaled
from pps_drake.planning.reach_avoid import plan_reach
from pps_drake.planning.wrist import fit_wrist_sweep, wrist_target

GRASP_STEPS = (
    "look_target",
    "look_target_again",
    "plan_grasp",
    "servo",
    "wrist_sweep",
    "wrist_look",
    "wrist_turn",
    "look_retreat",
    "release",
    "look_end",
    "look_again",
    "replan",
    "halt_on_beam",
    "retreat",
)
DECISION_PERIOD = 0.02  # s
JOINT_SPEED = 0.5  # rad/s of the fastest joint: the speed at which the graph's videos were made
MIN_MOVE = 0.3  # s
SETTLE = 0.3  # s at the end of every move before the next step
RELEASE = 1.0  # s the ungrasp command is held
CLOSED_BY = 0.1  # the hand has closed when it is this much less open than commanded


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
    # Grasp trials: the method of agent.grasping.METHODS, the gripper opening in [0, 1]
    # during the approach, and optionally a trajectory to repeat instead of planning one
    # (Experiment 1): ``replay`` = {"path": [...], "n_f": int | None, "q_final": [...] | None}.
    method: str = "baseline"
    opening: float = 1.0
    replay: dict | None = None
    # ``wrist``: the angle (rad, in [0, π)) the agent turns the opening to from the target's
    # axis: the one it learned (grasp-wrist), or each in turn while it practises.
    wrist_offset: float | None = None
    # Whether the agent uses synchronous contact where its graph has the moments for it
    # (off: the ablation of the reach report).
    synchronous: bool = True


@dataclass
class Memory:
    node: int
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
    q: np.ndarray | None = None  # commanded configuration when off the graph's nodes
    opening: float = 1.0
    ungrasp: float = 0.0
    target: TargetView | None = None
    servo_goals: list = field(default_factory=list)  # of the closed-loop final move
    # ``closed-loop``: the target's colour at the first look, by which it is re-found, its
    # pixels of that colour when the attempt was planned, and whether a beam break stops the
    # arm where it is (during the final move).
    target_colour: np.ndarray | None = None
    target_seen: np.ndarray | None = None
    first_target: TargetView | None = None  # the target as the first look saw it
    halt_on_beam: bool = False
    grasp: dict = field(default_factory=dict)  # what a grasp trial planned and perceived
    task: Task = field(default_factory=Task)  # what the experimenter asks of this trial
    knowledge: Knowledge = field(default_factory=Knowledge)  # what the agent has learned

    def __deepcopy__(self, memo) -> Memory:
        """Drake copies the agent's state at every decision (``_update``), and a full deep
        copy of a growing log was a seventh of a trial's time. The copy is one level deep:
        its own lists and dicts, sharing what they hold (records, masks) with the state it
        came from, which the simulator then discards."""
        copied = copy.copy(self)
        for name, value in vars(self).items():
            if isinstance(value, list | dict):
                setattr(copied, name, type(value)(value))
        return copied


class PpsAgent(LeafSystem):
    """The agent over ``graph``; ``knowledge`` and ``task`` are those of a context's default
    state (``start`` gives a context others)."""

    def __init__(
        self, graph: PpsGraph, knowledge: Knowledge | None = None, task: Task | None = None
    ):
        super().__init__()
        graph = graph.sealed()  # the agent's own part of the graph, no scenario
        self.graph = graph
        self.cameras = sorted(graph.cameras)
        self._shape = graph.cameras[self.cameras[0]].rgb.shape[1:3]
        # Whether the graph has the moments of synchronous contact (a task may not use them).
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
        self.depth_cameras = [c for c in self.cameras if graph.cameras[c].depth is not None]
        self._depths = {
            c: self.DeclareAbstractInputPort(
                f"{c}.depth_image", AbstractValue.Make(ImageDepth32F(w, h))
            )
            for c in self.depth_cameras
        }
        if self.depth_cameras:
            # [measured opening in [0, 1], 1. while the Palmar reflex holds the hand closed]
            self._gripper = self.DeclareVectorInputPort("gripper_state", 2)
        memory = self.initial_memory(task or Task(), knowledge or Knowledge())
        self._memory = self.DeclareAbstractState(AbstractValue.Make(memory))
        self.DeclarePeriodicUnrestrictedUpdateEvent(DECISION_PERIOD, 0.0, self._update)
        self.DeclareVectorOutputPort(
            "arm_position",
            7,
            self._calc_arm,
            prerequisites_of_calc={self.all_state_ticket(), self.time_ticket()},
        )
        self.DeclareVectorOutputPort(
            "gripper_opening",
            1,
            lambda c, o: o.SetFromVector([self.memory(c).opening]),
            prerequisites_of_calc={self.all_state_ticket()},
        )
        self.DeclareVectorOutputPort(
            "ungrasp",
            1,
            lambda c, o: o.SetFromVector([self.memory(c).ungrasp]),
            prerequisites_of_calc={self.all_state_ticket()},
        )
        self.DeclareVectorOutputPort(
            "status", 3, self._calc_status, prerequisites_of_calc={self.all_state_ticket()}
        )

    # ----------------------------------------------------------------- access
    def memory(self, context: Context) -> Memory:
        return context.get_abstract_state(self._memory).get_value()

    def initial_memory(self, task: Task, knowledge: Knowledge) -> Memory:
        """The state a trial of ``task`` starts from: find out where the arm is
        (proprioception), then look before acting."""
        steps = {
            "babble": [("look", "first")],
            "reach": [("look", "first"), ("plan",)],
            "reach-avoid": [("look", "first"), ("sync",), ("look", "all"), ("plan",)],
            "grasp": [("look_target",), ("look_target_again",), ("plan_grasp",)],
        }
        if task.mode not in steps:
            raise ValueError(f"unknown task mode {task.mode!r}")
        if task.mode == "grasp" and not self.depth_cameras:
            raise ValueError("a grasp task needs a graph of RGB-D percepts (a depth camera)")
        memory = Memory(node=0, task=task, knowledge=knowledge)
        memory.queue = [("locate",), *steps[task.mode]]
        return memory

    def start(self, context: Context, task: Task, knowledge: Knowledge) -> None:
        """Sets the agent's state in its ``context`` to the start of a trial of ``task`` with
        ``knowledge``."""
        context.get_mutable_abstract_state(self._memory).set_value(
            self.initial_memory(task, knowledge)
        )

    @functools.cached_property
    def _topology(self):
        """The graph as networkx, for the reach planner."""
        return self.graph.to_networkx()

    @functools.cached_property
    def _planner(self) -> GraspPlanner:
        """The grasp planner over the first depth camera's percepts."""
        return GraspPlanner.of(self.graph, self.depth_cameras[0])

    # ----------------------------------------------------------------- outputs
    def _calc_arm(self, context: Context, output: BasicVector) -> None:
        memory = self.memory(context)
        if memory.motion is None:
            output.SetFromVector(self._commanded(memory))
            return
        q0, q1, t0, duration = memory.motion
        s = np.clip((context.get_time() - t0) / duration, 0.0, 1.0)
        output.SetFromVector(q0 + s * (q1 - q0))

    def _calc_status(self, context: Context, output: BasicVector) -> None:
        memory = self.memory(context)
        output.SetFromVector([memory.edges_done, memory.syncs, float(memory.done)])

    def _commanded(self, memory: Memory) -> np.ndarray:
        """Where the agent last sent its arm: its node, or ``memory.q`` when off the nodes."""
        return self.graph.q[memory.node] if memory.q is None else memory.q

    # ----------------------------------------------------------------- decisions
    def _update(self, context: Context, state: State) -> None:
        # ``state`` is Drake's copy of the current state: change it in place.
        memory: Memory = state.get_mutable_abstract_state(self._memory).get_value()
        t = context.get_time()
        if memory.halt_on_beam and self._gripper.Eval(context)[1] > 0.5:
            self._halt(memory, t)
        while t + 1e-9 >= memory.busy_until and not memory.done:
            if not memory.queue:
                if memory.task.mode == "babble":
                    self._enqueue_edge(memory, self._random_edge(memory))
                else:
                    memory.done = True
                    break
            step = memory.queue.pop(0)
            if self._do(step, memory, context, t):
                break  # the step takes time (a move) or hands over to the experimenter

    def _do(self, step: tuple, memory: Memory, context: Context, t: float) -> bool:
        kind = step[0]
        if kind in ("move", "move_q"):
            q0 = self._commanded(memory)
            q1 = self.graph.q[step[1]] if kind == "move" else np.asarray(step[1], float)
            duration = max(np.abs(q1 - q0).max() / JOINT_SPEED, MIN_MOVE)
            memory.motion = (q0, q1, t, duration)
            if kind == "move":
                memory.node, memory.q = step[1], None
            else:
                memory.q = q1
            memory.busy_until = t + duration + SETTLE
            return True
        if kind in GRASP_STEPS:
            return self._grasp_step(step, memory, context, t)
        if kind == "locate":
            q = self._position.Eval(context)
            memory.node = int(np.argmin(np.linalg.norm(self.graph.q - q, axis=1)))
            return False
        if kind == "look":
            self._look(step[1], memory, context)
            return False
        if kind == "sync":
            memory.halt_on_beam = False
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

    # ----------------------------------------------------------------- grasp trials
    def _camera_view(self, context: Context) -> tuple[str, np.ndarray, np.ndarray]:
        camera = self.depth_cameras[0]
        rgb = self._images[camera].Eval(context).data[..., :3]
        depth = np.array(self._depths[camera].Eval(context).data[..., 0])
        return camera, np.array(rgb), depth

    def _grasp_step(self, step: tuple, memory: Memory, context: Context, t: float) -> bool:
        """The grasp trial's own steps (module docstring); True when the step takes time."""
        kind = step[0]
        camera, rgb, depth = self._camera_view(context)
        stored = self.graph.cameras[camera]
        record = memory.grasp
        if kind == "look_target":
            found = segment(rgb, stored.rgb[memory.node], 1)
            mask = found[0] if found else np.zeros(self._shape, bool)
            memory.target = TargetView.from_image(mask, depth)
            memory.target_colour = colour_of(rgb, mask)
            memory.target_seen = self._coloured(memory, rgb)
            memory.first_target = memory.target
            record["start_node"] = memory.node
            record["target_pixels"] = int(mask.sum())
            record["target_centre"] = memory.target.centre.tolist()
            memory.busy_until = t + DECISION_PERIOD  # the next look sees another frame
            return True
        elif kind == "look_target_again":
            # Two looks at a target no move has touched: how much image noise alone changes
            # its percept, the unchanged cluster of the practice's IOUs (grasp._threshold).
            found = segment(rgb, stored.rgb[memory.node], 1)
            record["start_iou"], record["start_shift"] = self._persistence(
                memory, found[:1], stored.robot[memory.node], depth
            )
        elif kind == "plan_grasp":
            self._plan_grasp(memory)
        elif kind == "look_again":
            self._look_again(memory, rgb, depth, stored.rgb[memory.node])
        elif kind == "replan":
            self._replan(memory)
        elif kind == "retreat":
            self._retreat(memory)
        elif kind == "halt_on_beam":  # closed-loop: a beam break stops the final move
            memory.halt_on_beam = True
        elif kind == "servo":
            return self._servo(step[1], step[2], memory, context, rgb, depth)
        elif kind == "wrist_sweep":
            self._wrist_sweep(memory)
        elif kind == "wrist_look":
            look = self._planner.wrist_look(self._commanded(memory), rgb, depth)
            row = {"turn": step[1]}
            if look is not None:
                row |= {"angle": look.angle, "weight": look.weight, "finger": look.finger.tolist()}
            record["wrist"]["sweep"].append(row)
        elif kind == "wrist_turn":
            self._wrist_turn(step[1], memory)
        elif kind == "look_retreat":
            n_p = memory.node
            mask = object_after_move(rgb, stored.rgb[n_p], stored.gripper[n_p], CHANGE_THRESHOLD)
            parts = connected_components(mask, MIN_OBJECT_AREA)
            opening, held = (float(v) for v in self._gripper.Eval(context))
            record["opening_measured"] = opening
            record["hand_closed"] = opening < memory.opening - CLOSED_BY
            record["reflex_held"] = held > 0.5
            # A grasp as the agent perceives it (§V): the object's mask left its place for
            # the hand, while the reflex holds the hand closed. Neither alone will
            # do: a block pushed along by open fingers seems to follow; a hand that closed
            # on nothing, or on a block that stays put, has closed. The measured opening is
            # no guide to the reflex: it can fire on the retreat, the fingers still closing.
            # Judged by the target's colour where it is known (``in_hand``), else by the
            # change from the node's stored image (``followed_hand``).
            followed = None
            if memory.target_colour is not None and memory.target_seen is not None:
                followed = in_hand(
                    rgb,
                    stored.rgb[n_p],
                    stored.gripper[n_p],
                    memory.target_colour,
                    memory.target_seen,
                    CHANGE_THRESHOLD,
                )
            record["in_hand_by_colour"] = followed
            if followed is None:
                followed = followed_hand(
                    parts[0] if parts else np.zeros(self._shape, bool),
                    gripper_segment(rgb),
                    stored.hand_centre[n_p][:2],
                    memory.target.centre[:2],
                )
            record["object_followed_hand"] = followed
            record["perceived_grasp"] = bool(followed) and record["reflex_held"]
            memory.syncs += 1  # the experimenter looks at the retreat
            memory.busy_until = t + DECISION_PERIOD
            return True
        elif kind == "release":
            if step[1] and (record.get("hand_closed") or record.get("reflex_held")):
                memory.ungrasp = 1.0
                memory.busy_until = t + RELEASE
                return True
            memory.ungrasp = 0.0
        elif kind == "look_end":
            found = segment(rgb, stored.rgb[memory.node], None)
            record["end_iou"], record["end_shift"] = self._persistence(
                memory, found, stored.robot[memory.node], depth
            )
            memory.done = True
            return True
        return False

    def _servo(self, left: int, phase: int, memory: Memory, context: Context, rgb, depth) -> bool:
        """One look of the closed-loop final move towards its ``phase``-th goal: on to the
        next goal when near it, out of looks or stalled; stop when the hand has closed (the
        reflex), is unseen, or is through the last goal; else move one eq.-4 step from the
        hand as seen and look again. ``closed-loop`` also re-aims at the target as it is seen
        now, lets a beam break halt the arm (``_halt``) and, when an attempt ends without
        the reflex, backs off and tries again (``_retry``)."""
        trace = memory.grasp.setdefault("servo", [])
        attempt = len(memory.grasp.get("attempts", []))
        q = self._commanded(memory)
        opening, held = (float(v) for v in self._gripper.Eval(context))
        closed_loop = memory.task.method == "closed-loop"
        goals = memory.servo_goals
        stop = None
        if closed_loop and held > 0.5:
            stop = "beam"
        elif opening < memory.opening - SERVO_CLOSED_BY:
            stop = "hand closed"  # by the reflex, or (closed-loop: held is 0) pressed shut
        elif closed_loop:
            stop = self._reaim(memory, rgb, depth)
        look = None
        if stop is None:
            frozen = self._planner.wrist if memory.task.method == "wrist" and phase else None
            look = self._planner.servo(q, rgb, depth, goals[phase], frozen)
            if look is None:
                stop = "hand unseen"
        if look is not None:
            row = {"phase": phase, "error": look.error, "opening": opening, "attempt": attempt}
            trace.append(row)
            mine = [r for r in trace if r.get("attempt", 0) == attempt]
            if _astray(mine):
                if closed_loop:
                    stop = "astray"
                else:
                    # The local models lead the hand away: the agent makes the graph's own
                    # final move instead, as the cosine method would.
                    trace.append({"phase": phase, "stop": "astray", "opening": opening})
                    memory.queue[:0] = [("move", memory.grasp["plan"]["n_f"])]
                    return False
            elif look.error < SERVO_DONE or left <= 0 or _stalled(mine, phase):
                if phase + 1 < len(goals):
                    after = [("servo", SERVO_STEPS, phase + 1)]
                    if memory.task.method == "wrist" and phase == 0:
                        after.insert(0, ("wrist_sweep",))
                    memory.queue[:0] = after
                    return False
                stop = "near" if look.error < SERVO_DONE else "looks"
        if stop:
            trace.append({"phase": phase, "stop": stop, "opening": opening, "attempt": attempt})
            memory.grasp["plan"]["q_servo"] = [float(v) for v in q]
            memory.halt_on_beam = False
            if closed_loop and stop != "beam":
                self._retry(memory, stop)
            return False
        memory.halt_on_beam = closed_loop
        memory.queue[:0] = [("move_q", look.q_next), ("servo", left - 1, phase)]
        return False

    def _halt(self, memory: Memory, t: float) -> None:
        """The beam has broken during the final move (``closed-loop``): the arm stops where
        its command is now, so that the hand does not push on through what is between the
        fingers while they close."""
        memory.halt_on_beam = False
        if memory.motion is None:
            return
        q0, q1, t0, duration = memory.motion
        s = float(np.clip((t - t0) / duration, 0.0, 1.0))
        q = q0 + s * (q1 - q0)
        memory.motion = (q, q, t, duration)
        memory.q = q
        memory.busy_until = min(memory.busy_until, t + SETTLE)
        memory.grasp["halted"] = {"t": t, "q": [float(v) for v in q], "share": s}

    def _reaim(self, memory: Memory, rgb, depth) -> str | None:
        """Re-finds the target (``closed-loop``) and moves the servo's goals to where it is
        seen now; "target moved" when it has left its place (a push), else None."""
        seen, colour = memory.target_seen, memory.target_colour
        if colour is None or seen is None or not seen.any():
            return None
        hand = gripper_segment(rgb)
        now = refind_target(rgb, colour, seen, hand)
        if target_moved(seen, now, hand):
            return "target moved"
        first = memory.grasp.get("target_pixels") or 0
        if now.sum() >= REAIM_SHARE * first:
            view = TargetView.from_image(now, depth)
            if np.all(np.isfinite(view.centre)):
                n_p = memory.grasp["plan"]["path"][-1]
                memory.servo_goals = self._planner.servo_goals(n_p, view.centre, SERVO_STANDOFF)
                memory.grasp.setdefault("reaimed", []).append(view.centre.tolist())
        return None

    def _retry(self, memory: Memory, why: str) -> None:
        """Ends an attempt of ``closed-loop`` that the reflex did not end: back off to n_p,
        look at the target again and plan another final edge (``_look_again``,
        ``_replan``), RETRIES times at most; then the trial goes on to its retreat."""
        plan = memory.grasp["plan"]
        attempts = memory.grasp.setdefault("attempts", [])
        attempts.append({"n_p": plan["path"][-1], "n_f": plan["n_f"], "why": why})
        if len(attempts) > RETRIES:
            return
        memory.queue[:] = [("move", plan["path"][-1]), ("look_again",), ("replan",)]

    def _look_again(self, memory: Memory, rgb, depth, stored: np.ndarray) -> None:
        """The target seen from n_p after backing off: the changed component nearest its last
        mask (else the largest), its colour kept from the first look; unchanged if none."""
        found = segment(rgb, stored, None)
        if not found:
            return
        around = near(memory.target.mask, TARGET_SEARCH_PX)
        overlaps = [int((m & around).sum()) for m in found]
        mask = found[int(np.argmax(overlaps))] if max(overlaps) else found[0]
        memory.target = TargetView.from_image(mask, depth)
        memory.target_seen = self._coloured(memory, rgb)
        memory.grasp["attempts"][-1]["target_centre"] = memory.target.centre.tolist()

    def _persistence(
        self, memory: Memory, found: list, robot: np.ndarray, depth: np.ndarray
    ) -> tuple[float | None, float | None]:
        """The target's persistent change from the first look to now, both from the start
        node, over the pixels clear of the arm there (``clear_of``: where the target shows
        beside the arm's edge, the edge's pixels flicker with image noise): eq. 8's IOU of
        its first mask and the best matching component now, and how far the centre
        (u, v, d) of that component lies from the first one's (scaled pixels; a move of a
        centimetre barely changes the IOU of a block a dozen pixels wide). (None, None)
        when fewer than MIN_OBJECT_AREA of its pixels were seen clear of the arm; (0.0,
        None) when nothing matches."""
        first = memory.first_target
        before = clear_of(first.mask, robot)
        if before.sum() < MIN_OBJECT_AREA:  # hidden by the arm: nothing to judge by
            return None, None
        now = [clear_of(m, robot) for m in found]
        ious = [iou(before, m) or 0.0 for m in now]
        if not ious or max(ious) == 0.0:
            return 0.0, None
        match = now[int(np.argmax(ious))]
        then = TargetView.from_image(before, first.depth).centre
        seen = TargetView.from_image(match, depth).centre
        shift = np.linalg.norm(scaled(seen, self._planner.k) - scaled(then, self._planner.k))
        return max(ious), float(shift) if np.isfinite(shift) else None

    @staticmethod
    def _approach(memory: Memory) -> ApproachModel | None:
        """The approach model the agent learned in its practice (``learning.approach``)."""
        data = memory.knowledge.grasp.get("approach")
        return ApproachModel.from_dict(data) if data and "model" in data else None

    def _coloured(self, memory: Memory, rgb) -> np.ndarray | None:
        """The target's pixels of its colour near its mask, by which ``_reaim`` judges."""
        if memory.target_colour is None:
            return None
        return refind_target(rgb, memory.target_colour, memory.target.mask, gripper_segment(rgb))

    def _replan(self, memory: Memory) -> None:
        """Plans the next attempt from n_p, leaving out the final edges already tried; when
        there is none, the trial goes on to its retreat."""
        record = memory.grasp["plan"]
        tried = frozenset((a["n_p"], a["n_f"]) for a in memory.grasp["attempts"])
        plan = self._planner.plan(
            memory.node, memory.target, "closed-loop", tried, self._approach(memory)
        )
        if plan is None or plan.n_f is None:
            self._queue_trial(memory, [], [])
            return
        path = record["path"] + plan.path[1:]
        record.update(path=path, n_f=int(plan.n_f), eq3=plan.info.get("eq3"))
        memory.servo_goals = self._planner.servo_goals(
            plan.n_p, memory.target.centre, SERVO_STANDOFF
        )
        moves = [("move", n) for n in plan.path[1:]]
        self._queue_trial(memory, moves, [("servo", SERVO_STEPS, 0)])

    def _wrist_sweep(self, memory: Memory) -> None:
        """Queues the wrist sweep (``wrist``, ours): the wrist joint turned through
        WRIST_SWEEP from where it is, towards the side its range allows, a look at each."""
        q = self._commanded(memory).copy()
        j = self._planner.wrist
        sense = 1.0 if q[j] + max(WRIST_SWEEP) <= self._planner.upper[j] else -1.0
        memory.grasp["wrist"] = {"joint": j, "start": float(q[j]), "sweep": []}
        steps = []
        for turn in WRIST_SWEEP:
            q_turned = q.copy()
            q_turned[j] += sense * turn
            steps += [("move_q", q_turned), ("wrist_look", float(sense * turn))]
        memory.queue[:0] = [*steps, ("wrist_turn", float(q[j]))]

    def _wrist_turn(self, start: float, memory: Memory) -> None:
        """Fits the sweep's model of the opening's angle, then turns the wrist so that the
        opening lies at ``Task.wrist_offset`` to the target's axis."""
        record = memory.grasp["wrist"]
        looks = [r for r in record["sweep"] if "angle" in r]
        try:
            model = fit_wrist_sweep(
                [r["turn"] for r in looks],
                [r["angle"] for r in looks],
                [r["weight"] for r in looks],
            )
        except ValueError as e:
            record["skipped"] = str(e)
            return
        finger = np.array(max(looks, key=lambda r: r["weight"])["finger"])
        axis = self._planner.target_axis(memory.target, finger)
        if axis is None:
            record["skipped"] = "the target has no visible axis"
            return
        offset = memory.task.wrist_offset
        if offset is None:
            raise ValueError("the wrist method needs Task.wrist_offset (learned by grasp-wrist)")
        turn = model.turn_for(axis[0] + offset)
        q = self._commanded(memory).copy()
        j = record["joint"]
        lower, upper = self._planner.lower[j], self._planner.upper[j]
        q[j] = wrist_target(start + turn, q[j], lower, upper)
        record.update(
            phase=model.phase,
            sense=model.sense,
            strength=model.strength,
            target_axis=axis[0],
            target_elongation=axis[1],
            offset=offset,
            joint_value=float(q[j]),
        )
        memory.queue[:0] = [("move_q", q)]

    def _plan_grasp(self, memory: Memory) -> None:
        """Plans (or takes the replayed trajectory), then queues the whole trial."""
        start = memory.node
        replay = memory.task.replay
        if replay is not None:
            path, n_f = [int(n) for n in replay["path"]], replay.get("n_f")
            q_final = replay.get("q_final")
            info = {"replayed": True}
        else:
            method = memory.task.method
            plan = self._planner.plan(start, memory.target, method, approach=self._approach(memory))
            if plan is None:  # no candidate final node: the agent stays where it is
                memory.grasp.update(
                    plan=None, hand_closed=False, object_followed_hand=None, perceived_grasp=False
                )
                memory.queue += [("look_end",)]
                return
            path, n_f, q_final, info = plan.path, plan.n_f, plan.q_final, plan.info
            info = info | {"candidates_count": plan.candidates}
        memory.grasp["plan"] = {
            "path": path,
            "n_f": None if n_f is None else int(n_f),
            "q_final": None if q_final is None else [float(v) for v in q_final],
            **info,
        }
        memory.opening = float(memory.task.opening)
        moves = [("move", n) for n in path[1:]]
        final = ("move_q", np.asarray(q_final, float)) if q_final is not None else ("move", n_f)
        # Without a local model anywhere (no node of N_J) the servo makes eq. 3's move.
        if memory.task.method in SERVOING and replay is None and len(self._planner.n_j_tips):
            n_p, c_t = path[-1], memory.target.centre
            memory.servo_goals = self._planner.servo_goals(n_p, c_t, SERVO_STANDOFF)
            final = ("servo", SERVO_STEPS, 0)
        halt = [("halt_on_beam",)] if memory.task.method == "closed-loop" else []
        self._queue_trial(memory, moves, [*halt, final])

    def _queue_trial(self, memory: Memory, moves: list, final: list) -> None:
        """Queues the rest of a grasp trial: the moves to n_p and the final move, the sync
        at arrival, then the retreat (``_retreat``)."""
        memory.queue += [*moves, *final, ("sync",), ("retreat",)]  # sync: the experimenter looks

    def _retreat(self, memory: Memory) -> None:
        """Queues the retreat to n_p and on along the plan's path until the hand is seen
        clear of the target (``retreat_index``), at least one edge back from where the arm
        is (a hand still at n_p, stopped there by a beam break, would not move at all), then
        the look, the release and the way back to the start."""
        path = memory.grasp["plan"]["path"]  # queued only after a plan
        centres = self.graph.cameras[self.depth_cameras[0]].hand_centre
        k = retreat_index(centres[path, :2], memory.target.centre[:2])
        if memory.q is None and memory.node == path[-1]:
            k = min(k, max(len(path) - 2, 0))
        memory.queue[:0] = [
            *[("move", n) for n in reversed(path[k:])],
            ("look_retreat",),
            ("release", True),
            ("release", False),
            *[("move", n) for n in reversed(path[:k])],
            ("look_end",),
        ]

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
        count = 1 if tag == "first" and memory.task.mode == "reach-avoid" else memory.task.objects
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

    def _edge_judge(self, memory: Memory) -> None:
        record = memory.current
        # Each object is judged on its pixels that neither another object (at either look:
        # the target pushed in front of an obstacle that stayed put) nor the arm's edge at
        # n_i (which flickers with image noise where an object shows beside it) covers.
        arm = {
            c: near(self.graph.cameras[c].robot[record.i], ARM_EDGE_PX)
            for c in self.cameras
            if self.graph.cameras[c].robot is not None
        }
        pairs = zip(memory.edge_start, memory.objects, strict=True)
        for k, (before, after) in enumerate(pairs):
            covered = others(memory.edge_start, k, memory.objects)
            for c in before.keys() & arm.keys():
                covered[c] = covered[c] | arm[c] if c in covered else arm[c]
            ious = persistence_ious(before, after, covered)
            record.ious.append(ious)
            record.bumped.append(bool(is_bump(ious, memory.knowledge.thresholds)))

    # ----------------------------------------------------------------- planning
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


def _stalled(trace: list[dict], phase: int, looks: int = SERVO_STALL) -> bool:
    """Whether the last ``looks`` looks of the servo's ``phase`` came no nearer its goal
    than the best before them (the hand pressed against the target, or a local model
    leading it astray)."""
    errors = [r["error"] for r in trace if r.get("phase") == phase and "error" in r]
    return len(errors) > looks and min(errors[-looks:]) >= min(errors[:-looks])


def _astray(trace: list[dict], factor: float = SERVO_ASTRAY) -> bool:
    """Whether the servo has taken the hand ``factor`` times farther from its first goal
    than it first saw it."""
    first = [r["error"] for r in trace if r.get("phase") == 0 and "error" in r]
    errors = [r["error"] for r in trace if "error" in r]
    return bool(first) and errors[-1] > factor * first[0] and trace[-1].get("phase") == 0
