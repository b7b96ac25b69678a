"""Carry and place (ours, beyond the grasp paper: "that control is relinquished with an
(easily learned) 'ungrasp' action", §III; a reliable grasp "used ... for larger tasks",
§VII). A place trial (``Task.mode == "place"``) is a grasp trial whose first look also finds
a flat mark on the table; once the agent perceives its grasp it looks at the block in its
hand, plans the carry in the PPS Graph to the node whose hand would hold the block over the
mark (``planning.place``), goes there along the graph's edges, lowers the block in the closed
loop of looks and small steps the grasp's final move uses, lets go, lifts its hand and looks
whether the block stands on the mark. Its steps are ``PlaceStep``s; its record is
``Memory.grasp["place"]``. Mixed into ``PpsAgent`` beside ``grasp.Grasping``, whose trial
it extends."""

from __future__ import annotations

from dataclasses import dataclass

import networkx as nx
import numpy as np
from pydrake.systems.framework import Context

from pps_drake.agent.grasp import Grasping, GraspStep, LookRetreat, Release
from pps_drake.agent.looks import TargetView
from pps_drake.agent.perception import (
    HAND_TOUCH_PX,
    MIN_SEEN,
    TARGET_COLOUR_TOLERANCE,
    TARGET_SEARCH_PX,
    segment,
)
from pps_drake.agent.servo import SERVO_DONE, SERVO_STALL, SERVO_STEPS, ServoStep
from pps_drake.agent.state import Memory
from pps_drake.agent.steps import Move, MoveQ, Step, Sync
from pps_drake.perception.masks import (
    colour_like,
    connected_components,
    gripper_segment,
    hand_centre,
    near,
    surface_fit,
    top_centre,
    without_depth_edges,
)
from pps_drake.planning.grasp import scaled, tip_points
from pps_drake.planning.place import (
    FLAT_RISE,
    PLACE_SHARE,
    base_point,
    carry_goal,
    carry_node,
    firm_grip,
    height,
    level_nodes,
    mark_share,
    rise,
    rise_at,
)
from pps_drake.planning.wrist import surface_normal

LIFT = 1.0  # finger vectors v_p above the place at which the carry ends and the hand rises to
CARRY_TILT = 30.0  # degrees from the grasp's fingers within which the carry's nodes hold them
LOWER_PX = 3.0  # scaled pixels: the lowering's steps aim at most this far
BELOW = 0.5  # finger vectors under the place that the lowering aims at, until the block touches
TOUCH_RISE = 0.005  # m: the held block's top this near the height it stood at, at the first
# look: it stands on the table again
MARK_RING = 16  # pixels: the table is fitted round a mark within this of it (``surface_fit``'s
# 24 reaches past the table's edge round a mark far out on it, a few dozen pixels across, where
# a flat mark then seems to rise 2-10 cm and is not told flat; chosen on those marks)


@dataclass(frozen=True)
class PlaceStep(Step):
    """A step of a place trial (module docstring)."""


@dataclass(frozen=True)
class PlanCarry(PlaceStep):
    """After the grasp's retreat look: the carry when the agent perceives its grasp, else
    the release and the way ``back`` (nodes) of a grasp trial."""

    back: tuple[int, ...]


@dataclass(frozen=True)
class Lower(PlaceStep):
    """One look of the lowering towards its ``phase``-th goal (0: LIFT over the place, 1:
    BELOW it), ``left`` looks left."""

    left: int
    phase: int


@dataclass(frozen=True)
class Lift(PlaceStep):
    """One look of the lift after the grasp, straight up from where the hand closed, ``left``
    looks left; then the look whether the block came with it, and the carry's plan, or the
    way ``back`` (nodes)."""

    left: int
    back: tuple[int, ...]


@dataclass(frozen=True)
class LookPlaced(PlaceStep):
    """After letting go and lifting the hand: whether the block stands on the mark."""


class Placing(Grasping):
    """The carry-and-place behaviour of ``PpsAgent``, which extends its grasp trials
    (module docstring)."""

    def _grasp_step(
        self, step: GraspStep | ServoStep | PlaceStep, memory: Memory, context: Context, t: float
    ) -> bool:
        if not isinstance(step, PlaceStep):
            return super()._grasp_step(step, memory, context, t)
        _, rgb, depth = self._camera_view(context)
        return self._place_step(step, memory, rgb, depth)

    def _look_retreat(self, memory: Memory, context: Context, rgb, stored, t: float) -> bool:
        """A place trial also feels its grasp: a hand the reflex holds, closed (``hand_closed``:
        a reflex that fired as the hand left may not have closed it yet) on something across
        its faces (``planning.place.firm_grip``), holds the block, though, lifted one finger
        vector, it barely moved in the image (``grasp.Grasping._look_retreat``)."""
        busy = super()._look_retreat(memory, context, rgb, stored, t)
        record = memory.grasp
        if memory.task.mode == "place" and not record["perceived_grasp"]:
            closed = record["reflex_held"] and record["hand_closed"]
            firm = firm_grip(record["opening_measured"], memory.opening)
            record["perceived_grasp"] = record["felt_grasp"] = bool(closed and firm)
        return busy

    def _objects(self, memory: Memory, rgb, stored, depth, first: bool) -> list[np.ndarray]:
        """In a place trial, every change from the node's ``stored`` image, largest first,
        less the mark (``_without_mark`` at the first look, ``_not_mark`` after)."""
        if memory.task.mode != "place":
            return super()._objects(memory, rgb, stored, depth, first)
        found = segment(rgb, stored, None)
        if not first:
            return self._not_mark(memory, found)
        robot = self.graph.cameras[self.depth_cameras[0]].robot[memory.node]
        return self._without_mark(memory, found, without_depth_edges(depth), robot)

    def _retreat(self, memory: Memory) -> None:
        """A place trial lifts the block straight up from where the hand closed (``_lift``)
        instead of retreating along the path: the path's nodes may hold the hand tilted, and
        a block held by its top turns with the hand and slips out."""
        if memory.task.mode != "place" or not len(self._planner.n_j_tips):
            super()._retreat(memory)  # without local models: back along the path
            return
        path = memory.grasp["plan"]["path"]
        memory.queue[:0] = [Lift(SERVO_STEPS, tuple(reversed(path)))]

    def _after_retreat(self, memory: Memory, back: list[Move]) -> list[Step]:
        if memory.task.mode != "place":
            return super()._after_retreat(memory, back)
        return [PlanCarry(tuple(m.node for m in back))]

    def _lift(self, step: Lift, memory: Memory, rgb, depth) -> None:
        """One look of the lift: the hand's tip half brought LIFT finger vectors up the
        table's normal from where the first look of the lift saw it, in eq.-4 steps of at
        most LOWER_PX; near it, stalled or out of looks, the look after the retreat
        (``grasp.LookRetreat``) and the carry's plan follow."""
        record = memory.grasp.setdefault("place", {})
        trace = record.setdefault("lift", [])
        planner, q = self._planner, self._commanded(memory)
        if "lift_goal" not in record:
            seen = self._tip(q, rgb, depth)
            up = planner.surface_normal(memory.first_target)  # the table's, at the target
            if seen is None or up is None:
                memory.queue[:0] = [LookRetreat(), PlanCarry(step.back)]
                return
            n_p = memory.grasp["plan"]["path"][-1]
            lift = LIFT * float(np.linalg.norm(planner.fingers[n_p]))
            record["lift_goal"] = (seen + lift * up).tolist()
        goal = np.array(record["lift_goal"])
        look = planner.servo(q, rgb, depth, goal, reach=LOWER_PX)
        if look is not None:
            trace.append(look.error)
            stalled = len(trace) > SERVO_STALL and min(trace[-SERVO_STALL:]) >= min(
                trace[:-SERVO_STALL]
            )
            if not (look.error < SERVO_DONE or step.left <= 0 or stalled):
                memory.queue[:0] = [MoveQ(look.q_next), Lift(step.left - 1, step.back)]
                return
        memory.queue[:0] = [LookRetreat(), PlanCarry(step.back)]

    def _tip(self, q, rgb, depth) -> np.ndarray | None:
        """The hand's tip half as seen now (scaled (u, v, d)), None when unseen."""
        _, gripper, depth, finger = self._planner.seen_hand(q, rgb, depth)
        centre = hand_centre(gripper, depth)
        if centre is None or finger is None:
            return None
        return scaled(tip_points(np.array(centre), finger), self._planner.k)

    def _place_step(self, step: PlaceStep, memory: Memory, rgb, depth) -> bool:
        """Carries out a step of the carry and place; True when it takes time."""
        match step:
            case PlanCarry():
                self._plan_carry(step.back, memory, rgb, depth)
            case Lift():
                self._lift(step, memory, rgb, depth)
            case Lower():
                self._lower(step.left, step.phase, memory, rgb, depth)
            case LookPlaced():
                self._look_placed(memory, rgb, depth)
                memory.done = True
                return True
            case _:
                raise ValueError(f"unknown step {step!r}")
        return False

    def _without_mark(
        self, memory: Memory, found: list[np.ndarray], depth, robot: np.ndarray
    ) -> list[np.ndarray]:
        """The first look's objects (``found``, largest first) less the mark, the largest
        flat one (rising less than FLAT_RISE above the surface fitted round it within
        MARK_RING, away from the other objects and the arm's stored ``robot`` mask), which
        the look keeps as ``memory.mark``."""
        flat = []
        for k, mask in enumerate(found):
            around = np.where(np.any([robot, *found[:k], *found[k + 1 :]], axis=0), np.nan, depth)
            surface = surface_fit(mask, around, outer=MARK_RING)
            height = None if surface is None else rise(mask, depth, surface)
            flat.append(height is not None and height < FLAT_RISE)
        marks = [m for m, f in zip(found, flat, strict=True) if f]
        record = memory.grasp.setdefault("place", {})
        if marks:
            memory.mark = TargetView.from_image(marks[0], depth)
            record["mark_centre"] = memory.mark.centre.tolist()
            record["mark_pixels"] = int(marks[0].sum())
        else:
            record["mark_centre"] = None
        return [m for m, f in zip(found, flat, strict=True) if not f]

    def _not_mark(self, memory: Memory, found: list[np.ndarray]) -> list[np.ndarray]:
        """``found`` less the components that overlap the mark's first mask."""
        if memory.mark is None:
            return found
        return [m for m in found if not (m & memory.mark.mask).any()]

    def _held(self, memory: Memory, rgb, depth) -> np.ndarray | None:
        """The held block's visible pixels: of its colour, against the hand as seen now."""
        if memory.target_colour is None:
            return None
        hand = gripper_segment(rgb)
        like = colour_like(rgb, memory.target_colour, TARGET_COLOUR_TOLERANCE) & ~hand
        against = near(hand, HAND_TOUCH_PX)
        touching = [p for p in connected_components(like, 1) if (p & against).any()]
        mask = np.any(touching, axis=0) if touching else None
        return mask if mask is not None and mask.sum() >= MIN_SEEN else None

    def _plan_carry(self, back: tuple[int, ...], memory: Memory, rgb, depth) -> None:
        """After the retreat look: with a perceived grasp and a mark seen, the carry to the
        node whose hand would hold the block LIFT above the mark, the lowering, and the
        release (``planning.place``); without, the release and the way back of a grasp
        trial (``grasp.Grasping._retreat``)."""
        record = memory.grasp["place"]
        why = self._carry_refused(memory)
        plan = None if why else self._carry_plan(memory, rgb, depth)
        if isinstance(plan, str):
            why, plan = plan, None
        if plan is None:
            record["carry"] = None
            record["why"] = why
            memory.queue[:0] = super()._after_retreat(memory, [Move(n) for n in back])
            return
        path, goals = plan
        record.update(carry=[int(n) for n in path], goal=goals[1].tolist())
        memory.servo_goals = [goals[0], goals[2]]
        memory.queue[:0] = [*[Move(n) for n in path[1:]], Lower(SERVO_STEPS, 0)]

    def _carry_refused(self, memory: Memory) -> str | None:
        if not memory.grasp.get("perceived_grasp"):
            return "no grasp perceived"
        if memory.mark is None or not np.all(np.isfinite(memory.mark.centre)):
            return "no mark seen"
        return None

    def _carry_plan(self, memory: Memory, rgb, depth) -> tuple[list[int], list[np.ndarray]] | str:
        """The carry's path (nodes from here) and where the hand's tip half is brought, in
        scaled (u, v, d): LIFT over the place, the place (where it holds the block on the
        mark), and BELOW it, where the lowering aims until the block touches; or why there
        is none."""
        planner, first, mark = self._planner, memory.first_target, memory.mark
        surface = surface_fit(first.mask, first.depth)
        if surface is None:
            return "no surface seen round the block"
        up = surface_normal(surface, first.centre[:2], planner.k)
        top = top_centre(first.mask, first.depth, surface)
        base = None if top is None else base_point(top, up, surface, planner.k)
        if base is None:
            return "the block's base not seen"
        table = surface_fit(mark.mask, mark.depth, outer=MARK_RING)
        if table is None:
            return "no table seen round the mark"
        at_mark = surface_normal(table, mark.centre[:2], planner.k)  # up, at the mark
        goal = carry_goal(mark.centre, top, base, planner.k)
        n_p = memory.grasp["plan"]["path"][-1]
        lift = LIFT * float(np.linalg.norm(planner.fingers[n_p]))
        level = set(range(self.graph.num_nodes))
        if len(planner.n_j_tips):  # the fingers as seen, by the nearest local model's sense
            _, _, _, finger = planner.seen_hand(self._commanded(memory), rgb, depth)
            if finger is None:
                return "the hand's fingers not seen"
            level = self._level_nodes(scaled(finger, planner.k)) | {memory.node}
        graph = planner.topology.subgraph(level)
        lengths, paths = nx.single_source_dijkstra(graph, memory.node, weight="weight")
        over = goal + lift * at_mark
        above = carry_node(planner.tips, over, np.array(sorted(lengths)))
        if above is None:
            return "no node's hand seen over the mark"
        # Rises along the rays, read across the surface at either place (``height``).
        standing = rise(first.mask, first.depth, surface)
        if standing is None:
            return "the block's height not seen"
        standing = height(standing, up)
        top_goal = scaled(mark.centre, planner.k) + rise_at(mark.centre, top, base, planner.k)
        memory.grasp["place"].update(
            above=above,
            table=table.tolist(),
            at_mark=at_mark.tolist(),
            standing=standing,
            top_goal=top_goal.tolist(),
        )
        return paths[above], [over, goal, goal - BELOW * lift / LIFT * at_mark]

    def _level_nodes(self, finger: np.ndarray) -> set[int]:
        """The nodes whose stored fingers point within CARRY_TILT of ``finger`` (scaled
        (u, v, d)), the fingers as seen holding the block: the carry keeps to them, so that
        the hand, and the block it holds by its top, turns little from how it grasped."""
        return set(level_nodes(self._planner.fingers, finger, CARRY_TILT).tolist())

    def _lower(self, left: int, phase: int, memory: Memory, rgb, depth) -> None:
        """One look of the lowering: first to LIFT over the place, until near it, stalled or
        out of looks; then down towards a goal BELOW the place, in eq.-4 steps of at
        most LOWER_PX from the hand as seen, until the held block's top stands within
        TOUCH_RISE of the height above the table it stood at at the first look
        (``planning.place.height``), the hand is stalled, or out of looks; then the
        experimenter looks, the hand lets go and rises to the carry's last node."""
        record = memory.grasp["place"]
        trace = record.setdefault("lower", [])
        held = self._held(memory, rgb, depth)
        table = np.array(record["table"])
        top = None if held is None else rise(held, without_depth_edges(depth), table)
        top = None if top is None else height(top, np.array(record["at_mark"]))
        goal = memory.servo_goals[phase]
        look = self._planner.servo(self._commanded(memory), rgb, depth, goal, reach=LOWER_PX)
        if look is not None:
            again = "hang" in record  # phase 0 again, towards goals moved by the hang
            row = {"phase": phase, "again": again, "error": look.error, "seen": look.seen.tolist()}
            trace.append(row | {"top": top})
            errors = [r["error"] for r in trace if (r["phase"], r["again"]) == (phase, again)]
            stalled = len(errors) > SERVO_STALL and min(errors[-SERVO_STALL:]) >= min(
                errors[:-SERVO_STALL]
            )
            touched = top is not None and top < record["standing"] + TOUCH_RISE
            if not (touched or look.error < SERVO_DONE or left <= 0 or stalled):
                memory.queue[:0] = [MoveQ(look.q_next), Lower(left - 1, phase)]
                return
            if phase == 0 and not touched:
                redo = "hang" not in record and self._hang(memory, rgb, depth, look.seen)
                memory.queue[:0] = [Lower(SERVO_STEPS, 0 if redo else 1)]
                return
            record["lowered"] = "touched" if touched else "stalled" if stalled else "looks"
        else:
            record["lowered"] = "hand unseen"
        record["held"] = held is not None  # not dropped on the way
        # Sync: the experimenter looks whether the block is still in the hand.
        release = [Release(True), Release(False)]
        memory.queue[:0] = [Sync(), *release, Move(record["above"]), LookPlaced()]

    def _hang(self, memory: Memory, rgb, depth, tip: np.ndarray) -> bool:
        """Over the place, the held block in the air: where its top's centre is seen from the
        hand's tip half (``record["hang"]``, scaled (u, v, d)); the place's goals move by it
        so that the block's top, not the tip half, comes to where the block's top stood on
        the mark. True when they moved (the hand goes over the place again)."""
        record = memory.grasp["place"]
        held = self._held(memory, rgb, depth)
        table = np.array(record["table"])
        top = None if held is None else top_centre(held, without_depth_edges(depth), table)
        record["hang"] = None
        if top is None:
            return False
        hang = scaled(top, self._planner.k) - tip
        record["hang"] = hang.tolist()
        shift = np.array(record["top_goal"]) - hang - np.array(record["goal"])
        memory.servo_goals = [g + shift for g in memory.servo_goals]
        return True

    def _look_placed(self, memory: Memory, rgb, depth) -> None:
        """Whether the block the agent let go of stands on the mark, as it sees them: where
        its top's centre is seen against where the carry meant to bring it (``top_goal``, the
        mark's centre and the block's own top above its base as it stood at the first look),
        that offset from the mark's centre within PLACE_SHARE of the mark's seen extent
        (``planning.place.on_mark``)."""
        record = memory.grasp["place"]
        mark, colour = memory.mark, memory.target_colour
        hand = gripper_segment(rgb)
        like = colour_like(rgb, colour, TARGET_COLOUR_TOLERANCE) & ~hand
        around = near(mark.mask, TARGET_SEARCH_PX)
        parts = [p for p in connected_components(like, MIN_SEEN) if (p & around).any()]
        record["perceived_place"] = False
        record["seen"] = None
        if not parts:
            return
        block = max(parts, key=lambda p: int(p.sum()))
        top = top_centre(block, without_depth_edges(depth), np.array(record["table"]))
        if top is None:
            return
        record["seen"] = top.tolist()
        off = scaled(top, self._planner.k) - np.array(record["top_goal"])
        record["mark_share"] = mark_share(mark.centre[:2] + off[:2], mark.mask)
        record["perceived_place"] = record["mark_share"] <= PLACE_SHARE
