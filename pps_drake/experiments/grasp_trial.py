"""One grasp-paper trial in the workcell, judged by ground truth (grasp paper §IV–VI).

The agent (``Task("grasp", ...)``) plans from its RGB-D image and its graph, reaches with the
gripper at its opening, retreats to n_p, lets go and goes back. The experimenter watches the
plant: where the target went, whether the reflex closed and on what, whether the target
followed the hand through the retreat, and whether an off-graph final move struck the table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.geometry import Role
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import EventStatus

from pps_drake.agent.knowledge import Knowledge
from pps_drake.agent.state import Status, Task
from pps_drake.experiments.results import ExperimentError, pose_to_list
from pps_drake.experiments.world import (
    TrialWorld,
    moved,
    resimulated_if_diverged,
    trial_scenario,
    trial_world,
)
from pps_drake.graph.pps_graph import PpsGraph
from pps_drake.workcell.collision import FeasibilityChecker
from pps_drake.workcell.experimenter import fingertip_positions, robot_plant, touches_robot
from pps_drake.workcell.scenario import ObjectPlacement, Scenario
from pps_drake.workcell.workcell import ROBOT

TARGET = "red_block"  # the grasp scenario's target: the paper's block with a main axis
HELD_TOLERANCE = 0.03  # m: a held object's centre keeps its place in the hand through the retreat
FOLLOW_FRACTION = 0.5  # ... and moves at least this share of the hand's displacement
MIN_LIFT = 0.02  # m: ... which is at least this: a hand that did not retreat lifted nothing
NEAR_TABLE = 0.10  # m: nodes whose fingertips are this near the table top make the region
MIN_REGION_NODES = 10  # ... or, in a graph with fewer of them, its lowest nodes over the table
PHASE_TIMEOUT = 240.0  # s of simulated time for one phase of a trial
PHASES = ("arrived", "retreated", "done")
STOP_SPEED = 0.02  # rad/s: the arm at rest, its fastest joint slower than this ...
STOP_TIME = 0.1  # s: ... for this long: a stop


@dataclass
class GraspSetting:
    """The scenario and graph of a run, the start (home) node and the placement region."""

    scenario: Scenario
    graph: PpsGraph
    home: int
    lower: np.ndarray  # (x, y) m
    upper: np.ndarray
    checker: FeasibilityChecker
    target: str = TARGET  # the object the trials place: the scenario's first
    plant: MultibodyPlant | None = None  # the robot alone (experimenter's kinematics)

    def __post_init__(self) -> None:
        if self.plant is None:
            self.plant = robot_plant(self.scenario)

    def region(self) -> dict:
        return {
            "x": [float(self.lower[0]), float(self.upper[0])],
            "y": [float(self.lower[1]), float(self.upper[1])],
        }


def grasp_setting(graph: PpsGraph, scenario: Scenario | None = None) -> GraspSetting:
    """Home is the node of the graph's largest component nearest the scenario's initial arm
    configuration (``PpsGraph.nearest_connected_node``). Targets go on the
    table where the graph's hand reaches: the 10th-90th percentiles of (x, y) of the nodes
    whose fingertips are within NEAR_TABLE above the table top (experimenter's kinematics;
    at least the MIN_REGION_NODES lowest over the table). The target is the first object of
    ``scenario`` (the experiment's), else of the scenario the graph was built in
    (``trial_scenario``)."""
    scenario = trial_scenario(graph, scenario)
    if not scenario.objects:
        raise ExperimentError(
            "the scenario has no objects; the grasp experiments place its first, the target"
        )
    target = next(iter(scenario.objects))
    home = graph.nearest_connected_node(np.array(scenario.initial_arm_position))
    plant = robot_plant(scenario)
    tips = fingertip_positions(plant, graph.q)
    x_table, y_table = scenario.table_position
    height = tips[:, 2] - scenario.table_top_height
    # The table top is 0.7 x 1.1 m (pps_drake/data/table); keep 8 cm inside its edges.
    over = (np.abs(tips[:, 0] - x_table) < 0.27) & (np.abs(tips[:, 1] - y_table) < 0.47)
    near = over & (height > -0.02) & (height < NEAR_TABLE)
    if near.sum() < MIN_REGION_NODES:  # a small graph: its lowest nodes over the table
        lowest = np.flatnonzero(over)[np.argsort(height[over])][:MIN_REGION_NODES]
        near = np.isin(np.arange(len(tips)), lowest)
    if near.sum() < 2:
        raise ValueError("the graph's hand never comes over the table: no placement region")
    lower = np.percentile(tips[near, :2], 10, axis=0)
    upper = np.percentile(tips[near, :2], 90, axis=0)
    checker = FeasibilityChecker(scenario)
    return GraspSetting(scenario, graph, home, lower, upper, checker, target, plant)


def grasp_placement(setting: GraspSetting, rng: np.random.Generator) -> ObjectPlacement:
    """Uniform (x, y) in the region and yaw in [0, 2π), clear of the arm at home."""
    q = setting.graph.q[setting.home]
    for _ in range(1000):
        x, y = rng.uniform(setting.lower, setting.upper)
        placement = ObjectPlacement(x=float(x), y=float(y), yaw=float(rng.uniform(0, 2 * np.pi)))
        if not touches_robot(setting.scenario, q, setting.target, placement):
            return placement
    raise RuntimeError("no clear placement found")


class _Watcher:
    """Follows the reflex through a trial: when it closes, what crosses the beam."""

    def __init__(self, world: TrialWorld, target: str):
        workcell = world.workcell
        self.world = world
        self.reflex = workcell.GetSubsystemByName("palmar_reflex")
        self.beam = workcell.GetSubsystemByName("break_beam")
        self.query = workcell.GetOutputPort("query_object")
        plant = world.plant
        inspector = workcell.GetSubsystemByName("scene_graph").model_inspector()
        self.names = {}
        for name in ("table", target):
            for body in plant.GetBodyIndices(plant.GetModelInstanceByName(name)):
                frame = plant.GetBodyFrameIdOrThrow(body)
                for geometry in inspector.GetGeometries(frame, Role.kProximity):
                    self.names[geometry] = name
                    if name == target:
                        # The target's centre in its body frame (its collision box's centre).
                        self.p_BC = inspector.GetPoseInFrame(geometry).translation()
        self.closures: list[dict] = []
        self._was_closed = False
        self._robot = plant.GetModelInstanceByName(ROBOT)
        self._q: np.ndarray | None = None
        self._moved_at: float | None = None  # when the arm first moved
        self._rest_since: float | None = None
        self.path_rad = 0.0
        self.stops = 0

    def motion(self, t: float) -> dict:
        """The arm's motion so far, as the experimenter measures it (issue 47's measures):
        the time since it first moved, its joint-space path length, and how often it came
        to rest (STOP_SPEED, STOP_TIME) on the way."""
        duration = None if self._moved_at is None else t - self._moved_at
        resting = self._rest_since is not None and t - self._rest_since >= STOP_TIME
        stops = self.stops - int(resting)  # a rest that lasts till now is at the target
        return {"duration_s": duration, "path_rad": self.path_rad, "stops": stops}

    def _follow_arm(self, t: float) -> None:
        plant, context = self.world.plant, self.world.plant_context
        q = plant.GetPositions(context, self._robot)[:7]
        speed = float(np.abs(plant.GetVelocities(context, self._robot)[:7]).max())
        if self._q is not None:
            self.path_rad += float(np.linalg.norm(q - self._q))
        self._q = q
        if speed >= STOP_SPEED:
            if self._moved_at is None:
                self._moved_at = t
            self._rest_since = None
        elif self._moved_at is not None and self._rest_since is None:
            self._rest_since = t
        elif self._rest_since is not None and t - self._rest_since >= STOP_TIME:
            self.stops += 1
            self._rest_since = float("inf")  # counted; a new stop needs motion first

    def check(self, context) -> None:
        self._follow_arm(context.get_time())
        closed = self.reflex.GetOutputPort("closed").Eval(self.reflex.GetMyContextFromRoot(context))
        if closed[0] > 0.5 and not self._was_closed:
            query = self.query.Eval(self.world.workcell.GetMyContextFromRoot(context))
            by = sorted({self.names.get(g, "other") for g in self.beam.breakers(query)})
            self.closures.append({"t": context.get_time(), "by": by})
        self._was_closed = closed[0] > 0.5

    def closed(self) -> bool:
        return self._was_closed


def _run_phase(world: TrialWorld, watcher: _Watcher, syncs: int) -> None:
    """Simulates until the agent has passed ``syncs`` sync points or is done."""
    port = world.agent.GetOutputPort("status")

    def monitor(context):
        watcher.check(context)
        status = Status.of(port.Eval(world.agent.GetMyContextFromRoot(context)))
        if status.done or status.syncs >= syncs:
            return EventStatus.ReachedTermination(world.agent, "phase over")
        return EventStatus.DidNothing()

    world.advance(PHASE_TIMEOUT, monitor)
    status = world.status()
    if not (status.done or status.syncs >= syncs):
        raise RuntimeError(f"the agent did not finish a phase in {PHASE_TIMEOUT} s")


@resimulated_if_diverged
def run_grasp_trial(
    setting: GraspSetting, knowledge: Knowledge, task: Task, placement: ObjectPlacement
) -> dict:
    """One trial with the target at ``placement``; returns what the agent planned and
    perceived beside the ground truth."""
    trial = simulate_trial(setting, knowledge, task, {setting.target: placement}, PHASES[:2])
    return grasp_record(setting, trial, task, placement)


@dataclass
class SimulatedTrial:
    """A grasp-paper trial as the experimenter saw it: the world it ran in, the watcher of
    the reflex, and the target's pose, the gripper's and whether the hand was closed at each
    sync point by name (and at ``start`` and ``done``)."""

    world: TrialWorld
    watcher: _Watcher
    frames: dict
    passed: int  # the sync points the agent passed
    motions: dict  # the arm's motion up to each snapshot (``_Watcher.motion``)


def simulate_trial(
    setting: GraspSetting,
    knowledge: Knowledge,
    task: Task,
    objects: dict[str, ObjectPlacement],
    phases: tuple[str, ...],
) -> SimulatedTrial:
    """Runs a trial of ``task`` with ``objects`` placed, looking at the target and the hand
    at the start, at each of the agent's sync points (named ``phases``, in order) and when
    the agent is done."""
    target = setting.target
    world = trial_world(setting.scenario, setting.graph, knowledge, task, objects, setting.home)
    watcher = _Watcher(world, target)
    gripper = world.plant.GetBodyByName("left_gripper")
    frames, motions = {}, {}

    def snapshot(phase: str) -> None:
        context = world.plant_context
        motions[phase] = watcher.motion(context.get_time())
        frames[phase] = (
            world.poses()[target],
            world.plant.EvalBodyPoseInWorld(context, gripper),
            watcher.closed(),
        )

    snapshot("start")
    done = False
    for k, phase in enumerate(phases, start=1):
        _run_phase(world, watcher, k)
        snapshot(phase)
        if world.status().done:
            done = True
            break
    if not done:
        _run_phase(world, watcher, 99)
    snapshot("done")
    return SimulatedTrial(world, watcher, frames, int(world.status().syncs), motions)


def grasp_record(
    setting: GraspSetting, trial: SimulatedTrial, task: Task, placement: ObjectPlacement
) -> dict:
    """The trial's record: the agent's account (``Memory.grasp``) and the ground truth."""
    record = dict(trial.world.memory().grasp)
    plan = record.get("plan")
    watcher = trial.watcher
    record["truth"] = _judge(setting, trial.frames, watcher, plan, watcher.p_BC)
    if "arrived" in trial.motions and plan is not None:  # to the grasp or the final move's end
        record["truth"]["motion"] = trial.motions["arrived"]
    record["placement"] = [placement.x, placement.y, placement.yaw]
    record["opening"] = task.opening
    record["method"] = task.method
    record["wrist_offset"] = task.wrist_offset  # rad, learned or practised; None for none
    return record


def _wrist_truth(X_WG, X_WB) -> dict:
    """The hand's pose against the block's on arrival: the angle (degrees, 0-90) between the
    line of the fingers' opening (the gripper's y axis, along which they slide) and the
    block's short side (its x axis), both seen from above, and the cosine of the fingers
    with straight down (1: pointing down)."""
    opening = X_WG.rotation().matrix()[:, 1]
    short = X_WB.rotation().matrix()[:, 0]
    a, b = opening[:2], short[:2]
    norms = np.linalg.norm(a) * np.linalg.norm(b)
    angle = np.degrees(np.arccos(min(1.0, abs(a @ b) / norms))) if norms > 0 else None
    down = -float(X_WG.rotation().matrix()[2, 2])
    return {
        "opening_to_short_side_deg": None if angle is None else float(angle),
        "fingers_down": down,
    }


def _landing(setting: GraspSetting, plan: dict, p_WC: np.ndarray) -> dict:
    """Where the final move sends the hand against where the target was when the agent
    planned: the distance (cm) from the fingertips at the final configuration (q_final of
    eq. 4, else n_f's) to the target's centre, in 3D and seen from above."""
    q_final = plan.get("q_final")
    q = np.asarray(q_final if q_final is not None else setting.graph.q[plan["n_f"]])
    gap = fingertip_positions(setting.plant, q)[0] - p_WC
    return {
        "landing_error_cm": 100 * float(np.linalg.norm(gap)),
        "landing_error_xy_cm": 100 * float(np.linalg.norm(gap[:2])),
    }


def _judge(
    setting: GraspSetting, frames: dict, watcher: _Watcher, plan: dict | None, p_BC: np.ndarray
) -> dict:
    X_start = frames["start"][0]
    if plan is None or "arrived" not in frames:
        X_end = frames["done"][0]
        return {
            "planned": False,
            "moved": bool(moved(X_start, X_end)),
            "grasp": False,
            "palmar_bump": False,
            "reach": bool(moved(X_start, X_end)),
            "struck_table": False,
            "closures": watcher.closures,
            "pose_end": pose_to_list(X_end),
        }
    X_arrived, X_WG_arrived, _ = frames["arrived"]
    X_retreat, X_WG_retreat, closed_at_retreat = frames["retreated"]
    # The target's place in the hand before and after the retreat, and how far each moved.
    # The block may turn in the fingers: its centre C, not its origin, is what stays put.
    p_in_hand = [
        X_WG.inverse() @ (X @ p_BC)
        for X, X_WG in ((X_arrived, X_WG_arrived), (X_retreat, X_WG_retreat))
    ]
    hand_shift = float(np.linalg.norm(X_WG_retreat.translation() - X_WG_arrived.translation()))
    object_shift = float(np.linalg.norm(X_retreat @ p_BC - X_arrived @ p_BC))
    held = float(np.linalg.norm(p_in_hand[1] - p_in_hand[0]))
    grasp = bool(
        closed_at_retreat
        and held < HELD_TOLERANCE
        and hand_shift >= MIN_LIFT
        and object_shift >= FOLLOW_FRACTION * hand_shift
    )
    by_target = any(setting.target in c["by"] for c in watcher.closures)
    struck = False
    if plan.get("q_final") is not None:
        q = setting.graph.q
        final = np.array([q[plan["path"][-1]], plan["q_final"]])
        struck = not bool(setting.checker.edges_free(final, np.array([[0, 1]]))[0])
    # A reach is "a persistent change in the visual percept of the target" (grasp paper
    # §IV): the target moved from its start to where it rests at the end, or the hand
    # closed on it (a grasp, a Palmar bump). A block tipped on arrival that settles back
    # where it stood was touched, not reached.
    touched = bool(moved(X_start, X_arrived))
    moved_by_reach = bool(moved(X_start, frames["done"][0]))
    return {
        **_wrist_truth(X_WG_arrived, X_arrived),
        **_landing(setting, plan, X_start @ p_BC),
        "planned": True,
        "moved": moved_by_reach,
        "moved_on_arrival": touched,
        "grasp": grasp,
        "palmar_bump": bool(by_target and not grasp),
        "reach": bool(moved_by_reach or grasp or by_target),
        "struck_table": struck,
        "held_shift": held,
        "hand_shift": hand_shift,
        "object_shift": object_shift,
        "closures": watcher.closures,
        "pose_start": pose_to_list(X_start),
        "pose_arrived": pose_to_list(X_arrived),
        "pose_end": pose_to_list(frames["done"][0]),
    }
