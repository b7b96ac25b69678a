"""What the agent keeps between decisions (``Memory``, Drake abstract state), what the
experimenter asks of a trial (``Task``), one edge's traversal as perceived
(``EdgeRecord``), what its ``status`` output tells the experimenter (``Status``), and the
timing of its moves."""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from pps_drake.agent.knowledge import Knowledge
from pps_drake.agent.looks import TargetView
from pps_drake.agent.perception import ObjectColours, ObjectViews
from pps_drake.agent.steps import Step

DECISION_PERIOD = 0.02  # s
JOINT_SPEED = 0.5  # rad/s of the fastest joint: the speed at which the graph's videos were made
MIN_MOVE = 0.3  # s
SETTLE = 0.3  # s at the end of every move before the next step
RELEASE = 1.0  # s the ungrasp command is held
CLOSED_BY = 0.1  # the hand has closed when it is this much less open than commanded


class Status(NamedTuple):
    """The agent's ``status`` output port by name, by which an experiment follows a trial:
    the edges it has completed, the sync points it has passed, and whether it is done
    (1.0) or not (0.0). ``Status.of`` reads the port's vector."""

    edges_done: float
    syncs: float
    done: float

    @classmethod
    def of(cls, vector) -> Status:
        return cls(*(float(v) for v in vector))


@dataclass
class EdgeRecord:
    """One forward-back-forward traversal as the agent perceived it."""

    edge: int
    i: int
    j: int
    features: list[list[str]]  # B per object (eq. 9), from the look before the move
    d: list[list[float]]  # D per object (eq. 10)
    ious: list[dict[str, float | None]]  # IOU(O, O'') per object and camera
    bumped: list[bool]  # perceived Bump per object: eq. 8, or after the third move
    # IOU(O'', O''') per object and camera: the third move, forward to n_j again
    ious_after: list[dict[str, float | None]] = field(default_factory=list)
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
    # Grasp trials: the method of agent.methods.METHODS, the gripper opening in [0, 1]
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
    """What the agent keeps between decisions, by the behaviour that writes it: the System's
    (its node, plan of steps, motion, status and outputs), babbling's and reaching's looks
    and edge records (``babble``, ``reach``), a grasp trial's target and record (``grasp``,
    ``servo``), and the trial's task and knowledge, which the experimenter gives."""

    # The System's (``system``): where the arm is, the plan and the motion under way.
    node: int
    queue: list[Step] = field(default_factory=list)  # the plan, in order (``steps``)
    motion: tuple | None = None  # (q_from, q_to, t_start, duration)
    busy_until: float = 0.0
    # Babbling's and reaching's (``babble``, ``reach``): the objects seen, the edges' records.
    objects: list[ObjectViews] = field(default_factory=list)
    colours: list[ObjectColours] = field(default_factory=list)  # each object's, first seen
    edge_start: list[ObjectViews] | None = None  # the objects as O saw them
    edge_judged: list[ObjectViews] | None = None  # and as O'' saw them
    current: EdgeRecord | None = None
    log: list[EdgeRecord] = field(default_factory=list)
    plan: list[int] = field(default_factory=list)
    plan_info: dict = field(default_factory=dict)
    # The System's ``status`` (``Status``) and its commands off the graph and to the gripper.
    edges_done: int = 0
    syncs: int = 0
    done: bool = False
    q: np.ndarray | None = None  # commanded configuration when off the graph's nodes
    opening: float = 1.0
    ungrasp: float = 0.0
    # A grasp trial's (``grasp``, ``servo``): the target as seen, the final move's goals.
    target: TargetView | None = None
    servo_goals: list = field(default_factory=list)  # of the closed-loop final move
    # ``closed-loop``: the target's colour at the first look, by which it is re-found, its
    # pixels of that colour when the attempt was planned, and whether a beam break stops the
    # arm where it is (during the final move).
    target_colour: np.ndarray | None = None
    target_seen: np.ndarray | None = None
    first_target: TargetView | None = None  # the target as the first look saw it
    aim_offsets: dict = field(default_factory=dict)  # n_p -> the first look's aim less c_t
    mark: TargetView | None = None  # a place trial's (``place``): the mark as first seen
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
