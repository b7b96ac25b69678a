"""The PPS agent as a Drake system (reach paper §I.C–D, §II.C–I).

Inputs: every camera's colour image and the measured joint angles; with a graph of RGB-D
percepts (the grasp paper) also the depth image and the gripper's state, its measured
opening and whether its reflex holds it closed (the hand's proprioception); nothing else.
Outputs: the commanded arm configuration, which moves along PPS Graph edges by linear
interpolation in joint space, the gripper opening and the ungrasp command, and a status
vector (``state.Status``: edges completed, sync points passed, done) by which an experiment
follows the trial.

Grasp trials (``Task.mode == "grasp"``, grasp paper §IV–VI) move along the planned path
once (no forward-back-forward), with the gripper at ``Task.opening``: look at the target
from the start node (twice), plan (``agent.grasp_planner``), go to n_p and make the final move (for
``cosine-servo`` a closed loop of looks and small steps, ``agent.servo``), retreat to n_p and
look whether the object followed the hand in the reflex's grip, let go (``ungrasp``) if it
did or the hand has closed, go back along the path and look at the target again.

Every edge is traversed forward-back-forward (§II.C): the agent looks at n_i (O_k(n_i, c)),
moves to n_j, back to n_i, looks again (O''_k(n_i, c)), moves to n_j once more and looks a
third time (O'''_k(n_j, c)); a Bump is judged from the two looks at n_i (eq. 8), or from
O'' and O''' on the pixels the arm leaves free at both nodes (the third move, which the
paper's agent does not observe).

Its plan lives in abstract state (``Memory``), a queue of typed steps (``agent.steps``, and
each behaviour's own in its module), and is advanced by a periodic update; ``_do`` carries
out the shared steps and hands a behaviour's to its handler by the step's type. A new
behaviour (placing, say) is one module beside ``babble``, ``reach`` and ``grasp``: its
mixin, its step type and handler, its constants, and one case in ``_do``. The
graph is the system's own; the trial's ``Task`` and what the agent has learned so far
(``Knowledge``, read at planning time) come with the state, so that one agent in one
workcell runs trial after trial: ``start`` sets a context up for the next one. Between
trials an experiment learns from the trial's records into the ``Knowledge`` it passes next.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, Context, LeafSystem, State
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from pps_drake.agent.babble import BabbleStep, Babbling, Look
from pps_drake.agent.grasp import GraspStep, LookTarget, LookTargetAgain, PlanGrasp
from pps_drake.agent.knowledge import Knowledge
from pps_drake.agent.place import PlaceStep, Placing
from pps_drake.agent.reach import Plan, Reaching, ReachStep
from pps_drake.agent.servo import ServoStep
from pps_drake.agent.state import (
    DECISION_PERIOD,
    JOINT_SPEED,
    MIN_MOVE,
    SETTLE,
    Memory,
    Status,
    Task,
)
from pps_drake.agent.steps import Locate, Move, MoveQ, Step, Sync
from pps_drake.graph.pps_graph import PpsGraph


class PpsAgent(Babbling, Reaching, Placing, LeafSystem):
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
            "status",
            len(Status._fields),
            self._calc_status,
            prerequisites_of_calc={self.all_state_ticket()},
        )

    def memory(self, context: Context) -> Memory:
        return context.get_abstract_state(self._memory).get_value()

    def initial_memory(self, task: Task, knowledge: Knowledge) -> Memory:
        """The state a trial of ``task`` starts from: find out where the arm is
        (proprioception), then look before acting."""
        steps = {
            "babble": [Look("first")],
            "reach": [Look("first"), Plan()],
            "reach-avoid": [Look("first"), Sync(), Look("all"), Plan()],
            "grasp": [LookTarget(), LookTargetAgain(), PlanGrasp()],
            "place": [LookTarget(), LookTargetAgain(), PlanGrasp()],  # a grasp, then the carry
        }
        if task.mode not in steps:
            raise ValueError(f"unknown task mode {task.mode!r}")
        if task.mode in ("grasp", "place") and not self.depth_cameras:
            raise ValueError(f"a {task.mode} task needs a graph of RGB-D percepts (a depth camera)")
        memory = Memory(node=0, task=task, knowledge=knowledge)
        memory.queue = [Locate(), *steps[task.mode]]
        return memory

    def start(self, context: Context, task: Task, knowledge: Knowledge) -> None:
        """Sets the agent's state in its ``context`` to the start of a trial of ``task`` with
        ``knowledge``."""
        context.get_mutable_abstract_state(self._memory).set_value(
            self.initial_memory(task, knowledge)
        )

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
        output.SetFromVector(Status(memory.edges_done, memory.syncs, float(memory.done)))

    def _commanded(self, memory: Memory) -> np.ndarray:
        """Where the agent last sent its arm: its node, or ``memory.q`` when off the nodes."""
        return self.graph.q[memory.node] if memory.q is None else memory.q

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

    def _do(self, step: Step, memory: Memory, context: Context, t: float) -> bool:
        """Carries out ``step``, the shared ones here, a behaviour's in its module; True when
        the step takes time (a move) or hands over to the experimenter."""
        match step:
            case Move() | MoveQ():
                q0 = self._commanded(memory)
                q1 = (
                    self.graph.q[step.node] if isinstance(step, Move) else np.asarray(step.q, float)
                )
                duration = max(np.abs(q1 - q0).max() / JOINT_SPEED, MIN_MOVE)
                memory.motion = (q0, q1, t, duration)
                if isinstance(step, Move):
                    memory.node, memory.q = step.node, None
                else:
                    memory.q = q1
                settle = SETTLE if isinstance(step, Move) or step.settle else 0.0
                memory.busy_until = t + duration + settle
                return True
            case GraspStep() | ServoStep() | PlaceStep():
                return self._grasp_step(step, memory, context, t)
            case Locate():
                q = self._position.Eval(context)
                memory.node = int(np.argmin(np.linalg.norm(self.graph.q - q, axis=1)))
                return False
            case BabbleStep():
                return self._babble_step(step, memory, context, t)
            case Sync():
                memory.halt_on_beam = False
                memory.syncs += 1
                memory.busy_until = t + DECISION_PERIOD  # the experimenter acts in between
                return True
            case ReachStep():
                return self._reach_step(step, memory)
        raise ValueError(f"unknown step {step!r}")
