"""Grasp trials (grasp paper §IV-VI): look at the target from the start node (twice),
plan (``agent.grasp_planner``), go to n_p and make the final move (along the graph's final
edge, to eq. 4's configuration, or for ``cosine-servo``, ``closed-loop`` and ``wrist`` a
loop of looks and small steps, ``agent.servo``), retreat and look whether the object
followed the hand in the reflex's grip, let go, go back and look again. Its steps are
``GraspStep``s; the trial's record is ``Memory.grasp``. Mixed into ``PpsAgent``: it uses the
agent's graph, depth camera and gripper ports."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import Context

from pps_drake.agent.grasp_planner import GraspPlanner
from pps_drake.agent.looks import TargetView
from pps_drake.agent.methods import BY_NAME, GRASP_METHODS
from pps_drake.agent.perception import (
    CHANGE_THRESHOLD,
    MIN_OBJECT_AREA,
    followed_hand,
    in_hand,
    object_after_move,
    refind_target,
    segment,
)
from pps_drake.agent.servo import (
    SERVO_STEPS,
    HaltOnBeam,
    Servo,
    Servoing,
    ServoStep,
)
from pps_drake.agent.state import CLOSED_BY, DECISION_PERIOD, RELEASE, Memory
from pps_drake.agent.steps import Move, MoveQ, Step, Sync
from pps_drake.learning.approach import ApproachModel
from pps_drake.perception.masks import (
    clear_of,
    colour_of,
    connected_components,
    gripper_segment,
    iou,
)
from pps_drake.planning.grasp import scaled

# The methods whose final move is the closed loop of ``agent.servo`` (``agent.methods``).
SERVOING = tuple(m.name for m in GRASP_METHODS if m.final_move == "servo")
RETREAT_PX = 12  # the retreat ends where the stored hand is seen this far from the target


@dataclass(frozen=True)
class GraspStep(Step):
    """A step of a grasp trial (module docstring)."""


@dataclass(frozen=True)
class LookTarget(GraspStep):
    """The first look at the target from the start node."""


@dataclass(frozen=True)
class LookTargetAgain(GraspStep):
    """The second look, which no move has come between: image noise's share of a change."""


@dataclass(frozen=True)
class PlanGrasp(GraspStep):
    """Plan (or take the replayed trajectory) and queue the whole trial."""


@dataclass(frozen=True)
class Retreat(GraspStep):
    """Queue the retreat, the look, the release and the way back."""


@dataclass(frozen=True)
class LookRetreat(GraspStep):
    """After the retreat: whether the object followed the hand in the reflex's grip."""


@dataclass(frozen=True)
class Release(GraspStep):
    """``ungrasp`` held for RELEASE when ``on`` and the hand has closed; off when not."""

    on: bool


@dataclass(frozen=True)
class LookEnd(GraspStep):
    """The last look from the start node; the trial is done."""


class Grasping(Servoing):
    """The grasping behaviour of ``PpsAgent`` (module docstring)."""

    @functools.cached_property
    def _planner(self) -> GraspPlanner:
        """The grasp planner over the first depth camera's percepts."""
        return GraspPlanner.of(self.graph, self.depth_cameras[0])

    def _camera_view(self, context: Context) -> tuple[str, np.ndarray, np.ndarray]:
        camera = self.depth_cameras[0]
        rgb = self._images[camera].Eval(context).data[..., :3]
        depth = np.array(self._depths[camera].Eval(context).data[..., 0])
        return camera, np.array(rgb), depth

    def _grasp_step(
        self, step: GraspStep | ServoStep, memory: Memory, context: Context, t: float
    ) -> bool:
        """The grasp trial's own steps and its final move's (``agent.servo``, module
        docstring); True when the step takes time."""
        camera, rgb, depth = self._camera_view(context)
        stored = self.graph.cameras[camera]
        record = memory.grasp
        match step:
            case ServoStep():
                return self._servo_step(step, memory, context, rgb, depth, stored.rgb[memory.node])
            case LookTarget():
                found = self._objects(memory, rgb, stored.rgb[memory.node], depth, first=True)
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
            case LookTargetAgain():
                # Two looks at a target no move has touched: how much image noise alone
                # changes its percept, the unchanged cluster of the practice's IOUs
                # (grasp._threshold).
                found = self._objects(memory, rgb, stored.rgb[memory.node], depth, first=False)
                record["start_iou"], record["start_shift"] = self._persistence(
                    memory, found[:1], stored.robot[memory.node], depth
                )
            case PlanGrasp():
                self._plan_grasp(memory)
            case Retreat():
                self._retreat(memory)
            case LookRetreat():
                return self._look_retreat(memory, context, rgb, stored, t)
            case Release():
                if step.on and (record.get("hand_closed") or record.get("reflex_held")):
                    memory.ungrasp = 1.0
                    memory.busy_until = t + RELEASE
                    return True
                memory.ungrasp = 0.0
            case LookEnd():
                found = segment(rgb, stored.rgb[memory.node], None)
                record["end_iou"], record["end_shift"] = self._persistence(
                    memory, found, stored.robot[memory.node], depth
                )
                memory.done = True
                return True
            case _:
                raise ValueError(f"unknown step {step!r}")
        return False

    def _objects(self, memory: Memory, rgb, stored, depth, first: bool) -> list[np.ndarray]:
        """The look's objects, of which the target is the first: the largest change from the
        node's ``stored`` image (the scene holds the target alone); ``first`` at the first
        look."""
        return segment(rgb, stored, 1)

    def _look_retreat(self, memory: Memory, context: Context, rgb, stored, t: float) -> bool:
        """After the retreat (``LookRetreat``): the perceived grasp, for the record; a sync
        point, at which the experimenter looks."""
        record = memory.grasp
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
                memory.queue += [LookEnd()]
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
        moves: list[Step] = [Move(n) for n in path[1:]]
        if BY_NAME[memory.task.method].smooth and replay is None:
            moves = []  # the servo leads the hand from the start node
        final: Step = MoveQ(np.asarray(q_final, float)) if q_final is not None else Move(n_f)
        # Without a local model anywhere (no node of N_J) the servo makes eq. 3's move.
        if memory.task.method in SERVOING and replay is None and len(self._planner.n_j_tips):
            n_p, c_t = path[-1], memory.target.centre
            memory.servo_goals = self._goals(memory, n_p, c_t)
            final = Servo(SERVO_STEPS, 0)
        halt = [HaltOnBeam()] if BY_NAME[memory.task.method].closed else []
        self._queue_trial(memory, moves, [*halt, final])

    def _goals(self, memory: Memory, n_p: int, c_t: np.ndarray) -> list[np.ndarray]:
        """The servo's goals from n_p for a target seen centred at c_t: the method's
        stand-offs short of its aim (``GraspMethod.aim``, ``.standoffs``), then the aim."""
        # The aim as the first look saw it, carried to where c_t is seen now: under the
        # hand the target's top is hidden.
        if n_p not in memory.aim_offsets:  # fitted once per n_p, not at every look
            first = memory.first_target
            offset = self._planner.aim(first, n_p, memory.task.method) - first.centre
            memory.aim_offsets[n_p] = np.where(np.isfinite(offset), offset, 0.0)
        aim = np.asarray(c_t, float) + memory.aim_offsets[n_p]
        return self._planner.servo_goals(n_p, aim, BY_NAME[memory.task.method].standoffs)

    def _queue_trial(self, memory: Memory, moves: list[Step], final: list[Step]) -> None:
        """Queues the rest of a grasp trial: the moves to n_p and the final move, the sync
        at arrival, then the retreat (``_retreat``)."""
        memory.queue += [*moves, *final, Sync(), Retreat()]  # Sync: the experimenter looks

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
        back = [Move(n) for n in reversed(path[:k])]
        memory.queue[:0] = [
            *[Move(n) for n in reversed(path[k:])],
            LookRetreat(),
            *self._after_retreat(memory, back),
        ]

    def _after_retreat(self, memory: Memory, back: list[Move]) -> list[Step]:
        """What follows the look after the retreat: let go, go ``back`` to the start along
        the path, look again."""
        return [Release(True), Release(False), *back, LookEnd()]


def retreat_index(path_uv: np.ndarray, target_uv: np.ndarray, min_px: float = RETREAT_PX) -> int:
    """Where along the path (N, 2) of stored hand centres (u, v) the retreat after the final
    move ends: the last node, n_p, if its hand is seen ``min_px`` or more from the target's
    centre, else the latest node before it that is, else the start. The paper retreats to
    n_p; in a graph of short edges n_p's hand lies so near the target that an object held
    in the fingers is seen barely to move (``followed_hand``), so the agent retreats until
    its hand is seen clear of where the target was."""
    gaps = np.linalg.norm(np.asarray(path_uv, float) - np.asarray(target_uv, float), axis=1)
    far = np.flatnonzero(~(gaps < min_px))  # NaN centres (hand unseen) count as far
    return int(far[-1]) if len(far) else 0
