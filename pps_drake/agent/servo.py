"""The closed-loop final move of a grasp trial (``cosine-servo``, ``closed-loop``,
``wrist``; ours, beyond the grasp paper's §V.D): from n_p the agent looks, makes one small
eq.-4 step from the hand as it sees it, and looks again, towards a stand-off short of the
target and then the target itself (``_servo``). ``closed-loop`` also re-finds the target
at every look and re-aims, lets a beam break halt the arm (``_halt``) and, when an attempt
ends without the reflex, backs off to n_p, looks again and tries another final edge
(``_retry``, ``_replan``); ``wrist`` turns the wrist at the stand-off after a sweep of looks
(``_wrist_sweep``, ``_wrist_turn``). Its steps are ``ServoStep``s, its tuning the constants
below (chosen on development seeds). Mixed into ``PpsAgent`` beside ``grasp.Grasping``,
whose trial it ends."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import Context

from pps_drake.agent.looks import TargetView
from pps_drake.agent.methods import BY_NAME
from pps_drake.agent.perception import (
    TARGET_SEARCH_PX,
    refind_target,
    segment,
    target_moved,
)
from pps_drake.agent.state import SETTLE, Memory
from pps_drake.agent.steps import Move, MoveQ, Step
from pps_drake.perception.masks import gripper_segment, near
from pps_drake.planning.wrist import fit_wrist_sweep, wrist_target

SERVO_STEPS = 15  # looks per goal before the agent goes on
SERVO_CLOSED_BY = 0.25  # the reflex has closed the hand (a finger pressed on something: less)
SERVO_DONE = 2.0  # (u, v, d) distance, pixels: near enough
SERVO_STALL = 3  # looks without coming nearer that end a phase of the servo
SERVO_ASTRAY = 1.5  # times its first distance from the stand-off: the servo has gone astray
# closed-loop's attempts after the first, each from n_p along another final edge.
RETRIES = BY_NAME["closed-loop"].retries
REAIM_SHARE = 0.6  # re-aim only where this share of the target's first area is seen
# The wrist sweep of ``wrist`` at the stand-off: looks at these turns of the wrist joint.
WRIST_SWEEP = tuple(np.radians(np.arange(0, 180, 30)))


@dataclass(frozen=True)
class ServoStep(Step):
    """A step of the closed-loop final move (module docstring)."""


@dataclass(frozen=True)
class Servo(ServoStep):
    """One look of the final move towards its ``phase``-th goal, ``left`` looks left."""

    left: int
    phase: int


@dataclass(frozen=True)
class HaltOnBeam(ServoStep):
    """From now on a beam break stops the arm where it is (``closed-loop``)."""


@dataclass(frozen=True)
class LookAgain(ServoStep):
    """Look at the target again from n_p, after backing off (``closed-loop``)."""


@dataclass(frozen=True)
class Replan(ServoStep):
    """Plan the next attempt from n_p (``closed-loop``)."""


@dataclass(frozen=True)
class WristSweep(ServoStep):
    """Queue the wrist sweep (``wrist``)."""


@dataclass(frozen=True)
class WristLook(ServoStep):
    """One look of the wrist sweep, the wrist joint turned by ``turn`` (rad)."""

    turn: float


@dataclass(frozen=True)
class WristTurn(ServoStep):
    """Fit the sweep's model and turn the wrist, which stood at ``start`` (rad)."""

    start: float


class Servoing:
    """The closed-loop final move of ``PpsAgent``'s grasp trials (module docstring)."""

    def _servo_step(
        self, step: ServoStep, memory: Memory, context: Context, rgb, depth, stored
    ) -> bool:
        """Carries out a step of the final move, from the camera's ``rgb`` and ``depth`` images
        and the current node's ``stored`` image; True when it takes time (none does)."""
        match step:
            case LookAgain():
                self._look_again(memory, rgb, depth, stored)
            case Replan():
                self._replan(memory)
            case HaltOnBeam():  # closed-loop: a beam break stops the final move
                memory.halt_on_beam = True
            case Servo():
                return self._servo(step.left, step.phase, memory, context, rgb, depth)
            case WristSweep():
                self._wrist_sweep(memory)
            case WristLook():
                normal = memory.grasp["wrist"].get("normal")
                look = self._planner.wrist_look(self._commanded(memory), rgb, depth, normal)
                row = {"turn": step.turn}
                if look is not None:
                    row |= {
                        "angle": look.angle,
                        "weight": look.weight,
                        "finger": look.finger.tolist(),
                    }
                memory.grasp["wrist"]["sweep"].append(row)
            case WristTurn():
                self._wrist_turn(step.start, memory)
            case _:
                raise ValueError(f"unknown step {step!r}")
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
        method = BY_NAME[memory.task.method]
        # ``smooth``: the arm is still moving; the step starts from where it is now.
        q = self._position.Eval(context) if method.smooth else self._commanded(memory)
        opening, held = (float(v) for v in self._gripper.Eval(context))
        closed_loop = method.closed
        transverse = method.transverse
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
            # ``transverse``: once this attempt's wrist has turned, it stays where it turned to.
            turned = transverse and memory.grasp.get("wrist", {}).get("attempt") == attempt
            frozen = (
                self._planner.wrist if turned or (memory.task.method == "wrist" and phase) else None
            )
            # The last goal, the aim, approached in short steps where the method says.
            reach = method.descent if phase == len(goals) - 1 else None
            posture = self.graph.q[memory.grasp["plan"]["path"][-1]] if method.smooth else None
            args = (goals[phase], frozen, turned, reach, posture)
            look = self._planner.servo(q, rgb, depth, *args)
            if look is None:
                stop = "hand unseen"
        if look is not None:
            row = {"phase": phase, "error": look.error, "opening": opening, "attempt": attempt}
            trace.append(row)
            mine = [r for r in trace if r.get("attempt", 0) == attempt]
            swept = [i for i, r in enumerate(mine) if r.get("swept")]
            if swept:  # the looks since the turn, which moved the hand as seen
                mine = mine[swept[-1] + 1 :]
            if _astray(mine):
                if closed_loop:
                    stop = "astray"
                else:
                    # The local models lead the hand away: the agent makes the graph's own
                    # final move instead, as the cosine method would.
                    trace.append({"phase": phase, "stop": "astray", "opening": opening})
                    memory.queue[:0] = [Move(memory.grasp["plan"]["n_f"])]
                    return False
            elif look.error < SERVO_DONE or left <= 0 or _stalled(mine, phase):
                if phase + 1 < len(goals):
                    after: list[Step] = [Servo(SERVO_STEPS, phase + 1)]
                    if memory.task.method == "wrist" and phase == 0:
                        after.insert(0, WristSweep())
                    elif phase == 0 and transverse and not turned:
                        # At the first stand-off: the sweep, the turn, and the stand-off again.
                        trace.append({"phase": 0, "swept": True, "attempt": attempt})
                        after = [WristSweep(), Servo(SERVO_STEPS, 0)]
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
        memory.queue[:0] = [MoveQ(look.q_next, settle=not method.smooth), Servo(left - 1, phase)]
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
                memory.servo_goals = self._goals(memory, n_p, view.centre)
                memory.grasp.setdefault("reaimed", []).append(view.centre.tolist())
        return None

    def _retry(self, memory: Memory, why: str) -> None:
        """Ends an attempt of ``closed-loop`` that the reflex did not end: back off to n_p,
        look at the target again and plan another final edge (``_look_again``,
        ``_replan``), RETRIES times at most; then the trial goes on to its retreat."""
        plan = memory.grasp["plan"]
        attempts = memory.grasp.setdefault("attempts", [])
        ended = {"n_p": plan["path"][-1], "n_f": plan["n_f"], "why": why, "q": plan["q_servo"]}
        turn = memory.grasp.get("wrist")
        if turn and turn.get("attempt") == len(attempts):  # kept: the next attempt's replaces it
            ended["wrist"] = {k: v for k, v in turn.items() if k != "sweep"}
        attempts.append(ended)
        if len(attempts) > BY_NAME[memory.task.method].retries:
            return
        memory.queue[:] = [Move(plan["path"][-1]), LookAgain(), Replan()]

    def _look_again(self, memory: Memory, rgb, depth, stored: np.ndarray) -> None:
        """The target seen from n_p after backing off: the changed component nearest its last
        mask (else the largest), its colour kept from the first look; unchanged if none."""
        found = segment(rgb, stored, None)
        if memory.mark is not None:  # a place trial's mark is no target
            found = [m for m in found if not (m & memory.mark.mask).any()]
        if not found:
            return
        around = near(memory.target.mask, TARGET_SEARCH_PX)
        overlaps = [int((m & around).sum()) for m in found]
        mask = found[int(np.argmax(overlaps))] if max(overlaps) else found[0]
        memory.target = TargetView.from_image(mask, depth)
        memory.target_seen = self._coloured(memory, rgb)
        memory.grasp["attempts"][-1]["target_centre"] = memory.target.centre.tolist()

    def _replan(self, memory: Memory) -> None:
        """Plans the next attempt from n_p, leaving out the final edges already tried; when
        there is none, the trial goes on to its retreat."""
        record = memory.grasp["plan"]
        tried = frozenset((a["n_p"], a["n_f"]) for a in memory.grasp["attempts"])
        plan = self._planner.plan(
            memory.node, memory.target, memory.task.method, tried, self._approach(memory)
        )
        if plan is None or plan.n_f is None:
            self._queue_trial(memory, [], [])
            return
        path = record["path"] + plan.path[1:]
        record.update(path=path, n_f=int(plan.n_f), eq3=plan.info.get("eq3"))
        memory.servo_goals = self._goals(memory, plan.n_p, memory.target.centre)
        moves = [Move(n) for n in plan.path[1:]]
        self._queue_trial(memory, moves, [Servo(SERVO_STEPS, 0)])

    def _wrist_sweep(self, memory: Memory) -> None:
        """Queues the wrist sweep (``wrist``, ours): the wrist joint turned through
        WRIST_SWEEP from where it is, towards the side its range allows, a look at each."""
        q = self._commanded(memory).copy()
        j = self._planner.wrist
        sense = 1.0 if q[j] + max(WRIST_SWEEP) <= self._planner.upper[j] else -1.0
        attempt = len(memory.grasp.get("attempts", []))
        memory.grasp["wrist"] = {"joint": j, "start": float(q[j]), "sweep": [], "attempt": attempt}
        if BY_NAME[memory.task.method].transverse:  # seen in the plane of the table
            normal = self._planner.surface_normal(memory.target)
            if normal is not None:
                memory.grasp["wrist"]["normal"] = normal.tolist()
        steps: list[Step] = []
        for turn in WRIST_SWEEP:
            q_turned = q.copy()
            q_turned[j] += sense * turn
            steps += [MoveQ(q_turned), WristLook(float(sense * turn))]
        memory.queue[:0] = [*steps, WristTurn(float(q[j]))]

    def _wrist_turn(self, start: float, memory: Memory) -> None:
        """Fits the sweep's model of the opening's angle, then turns the wrist so that the
        opening lies at ``Task.wrist_offset`` to the target's axis; where the sweep cannot
        say (no model, no axis), the wrist goes back to where it stood (``start``)."""
        record = memory.grasp["wrist"]
        back = self._commanded(memory).copy()
        back[record["joint"]] = start
        looks = [r for r in record["sweep"] if "angle" in r]
        try:
            model = fit_wrist_sweep(
                [r["turn"] for r in looks],
                [r["angle"] for r in looks],
                [r["weight"] for r in looks],
            )
        except ValueError as e:
            record["skipped"] = str(e)
            memory.queue[:0] = [MoveQ(back)]
            return
        finger = np.array(max(looks, key=lambda r: r["weight"])["finger"])
        if record.get("normal") is not None:
            finger = np.array(record["normal"])
        axis = self._planner.target_axis(memory.target, finger)
        if axis is None:
            record["skipped"] = "the target has no visible axis"
            memory.queue[:0] = [MoveQ(back)]
            return
        offset = memory.task.wrist_offset
        if BY_NAME[memory.task.method].transverse:
            offset = np.pi / 2  # the opening square to the target's main axis (§V.A)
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
        memory.queue[:0] = [MoveQ(q)]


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
