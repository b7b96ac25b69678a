"""Grasp trials (grasp paper §IV-VI): look at the target from the start node (twice),
plan (``agent.grasping``), go to n_p and make the final move (for ``cosine-servo`` and
``closed-loop`` a loop of looks and small steps, ``_servo``), retreat and look whether the
object followed the hand in the reflex's grip, let go, go back and look again. Mixed into
``PpsAgent``: it uses the agent's graph, depth camera and gripper ports."""

from __future__ import annotations

import functools

import numpy as np
from pydrake.systems.framework import Context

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
from pps_drake.agent.perception import (
    CHANGE_THRESHOLD,
    MIN_OBJECT_AREA,
    segment,
)
from pps_drake.learning.approach import ApproachModel
from pps_drake.perception.masks import (
    clear_of,
    colour_of,
    connected_components,
    gripper_segment,
    iou,
    near,
)
from pps_drake.planning.grasp import scaled
from pps_drake.planning.wrist import fit_wrist_sweep, wrist_target
from pps_drake.systems.pps_agent.state import (
    CLOSED_BY,
    DECISION_PERIOD,
    RELEASE,
    SETTLE,
    Memory,
)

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


class Grasping:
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
