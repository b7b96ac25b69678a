"""One trial's world: the workcell with the PPS agent in the loop, and the experimenter's
hands and eyes on it (placing objects, putting the arm at its start, judging by ground
truth). The agent itself only receives images and joint angles."""

from __future__ import annotations

import copy
import dataclasses
import functools
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator, SimulatorStatus
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.visualization import VisualizationConfig

from pps_drake.agent.knowledge import Knowledge
from pps_drake.agent.state import Status, Task
from pps_drake.agent.system import PpsAgent
from pps_drake.graph.pps_graph import PpsGraph
from pps_drake.workcell.ground_truth import ObjectPoses, PoseChange
from pps_drake.workcell.scenario import (
    DumpScenario,
    LoadScenarioText,
    ObjectPlacement,
    Scenario,
    with_objects,
)
from pps_drake.workcell.sleeping import CHECK_PERIOD, SleepingObjects
from pps_drake.workcell.workcell import ROBOT, GetPlant, MakeWorkcell, finger_positions

# The experimenter's judgement of a Bump: the object moved or turned by more than this.
MOVED_DISTANCE = 0.01  # m
MOVED_ANGLE = np.radians(8.0)
OFF_STAGE = (3.2, -1.3)  # (x, y) on the floor, behind or beside every camera's view


# A watched trial draws its scene only (no proximity, contact or inertia layers) at 30 Hz.
WATCHED = VisualizationConfig(
    publish_period=1 / 30,
    publish_proximity=False,
    publish_contacts=False,
    publish_inertia=False,
    enable_alpha_sliders=False,
)
_watcher: list[Meshcat] = []


@contextmanager
def watched_in(meshcat: Meshcat) -> Iterator[Meshcat]:
    """Every TrialWorld made inside the block draws its scene into ``meshcat`` and records
    it as an animation (``pps-drake replay``); the block's end stops the recording and
    publishes it. Only the experimenter watches: the agent's inputs are unchanged."""
    _watcher.append(meshcat)
    try:
        yield meshcat
    finally:
        _watcher.pop()
        meshcat.StopRecording()
        meshcat.PublishRecording()


def moved(X_before: RigidTransform, X_after: RigidTransform) -> bool:
    distance, angle = PoseChange(X_before, X_after)
    return distance > MOVED_DISTANCE or angle > MOVED_ANGLE


def trial_scenario(graph: PpsGraph, scenario: Scenario | None = None) -> Scenario:
    """The workcell a trial runs in: the scenario the graph was built in (its robot, cameras
    and physics, which the graph's percepts and a Learning Graph's simulated videos depend
    on), with the objects of ``scenario``, the experiment's, when given. (The command line
    refuses an experiment scenario that differs from the graph's in anything else,
    ``experiments.run``.)"""
    built = LoadScenarioText(graph.info.scenario_yaml, source="graph file scenario")
    if scenario is not None:
        built.objects = copy.deepcopy(scenario.objects)
    return built


class TrialWorld:
    """The workcell with every object of ``scenario`` and the agent over ``graph``: one
    diagram, built once, that runs trial after trial. ``start`` resets its context for the
    next trial (time, plant, reflex, command path and agent as built, then the trial's
    objects, arm and task), so a trial in a used world runs as in a new one
    (``tests/test_reuse.py``); ``trial_world`` keeps one per process."""

    def __init__(self, scenario: Scenario, graph: PpsGraph, meshcat: Meshcat | None = None):
        self.names_built = list(scenario.objects)
        scenario = with_objects(
            scenario, {name: self._off_stage(name) for name in self.names_built}
        )
        if meshcat is not None:
            scenario = dataclasses.replace(scenario, visualization=WATCHED)
        self.scenario = scenario
        self.graph = graph
        self.meshcat = meshcat
        builder = DiagramBuilder()
        self.workcell = builder.AddNamedSystem("workcell", MakeWorkcell(scenario, meshcat))
        self.agent = builder.AddNamedSystem("agent", PpsAgent(graph))
        _connect_agent(builder, self.workcell, self.agent, scenario)
        self.diagram = builder.Build()
        self.simulator = Simulator(self.diagram)
        self.context = self.simulator.get_mutable_context()
        self._as_built = self.context.Clone()
        self.plant = GetPlant(self.workcell)
        self.plant_context = self.plant.GetMyMutableContextFromRoot(self.context)
        self.names: list[str] = []
        self._query = self.workcell.GetOutputPort("query_object")
        self.sleeping = None
        if scenario.sleeping:
            inspector = self.workcell.GetSubsystemByName("scene_graph").model_inspector()
            robot = self.plant.GetModelInstanceByName(ROBOT)
            self.sleeping = SleepingObjects(self.plant, inspector, self.names_built, robot)

    def start(
        self,
        knowledge: Knowledge,
        task: Task,
        objects: dict[str, ObjectPlacement | None],
        start_node: int,
    ) -> TrialWorld:
        """Sets the world up for a trial of ``task``: ``objects`` (name -> placement;
        ``None`` = off stage; the world's others stay off stage too), the arm at
        ``start_node``, time 0. Returns the world."""
        missing = [name for name in objects if name not in self.names_built]
        if missing:
            raise ValueError(
                f"the trial places {missing}, which this world was not built with "
                f"(it has {self.names_built})"
            )
        self.context.SetTimeStateAndParametersFrom(self._as_built)
        self.agent.start(self.agent.GetMyMutableContextFromRoot(self.context), task, knowledge)
        self.names = list(objects)
        for name in self.names_built:
            self.place(name, objects.get(name))
        self._put_arm(self.graph.q[start_node])
        if self.sleeping is not None:
            self.sleeping.reset()
        self._tick = -1
        if self.meshcat is not None:
            self.meshcat.StartRecording(frames_per_second=30.0)
        self.simulator.Initialize()
        return self

    def _off_stage(self, name: str) -> ObjectPlacement:
        """Each object's own place on the floor, behind or beside every camera's view."""
        k = self.names_built.index(name)
        return ObjectPlacement(x=OFF_STAGE[0], y=OFF_STAGE[1] + 0.3 * k)

    def _put_arm(self, q: np.ndarray) -> None:
        robot = self.plant.GetModelInstanceByName(ROBOT)
        full = np.r_[q, finger_positions(1.0)]
        self.plant.SetPositions(self.plant_context, robot, full)
        interpolator = self.workcell.GetSubsystemByName("desired_state")
        interpolator.set_initial_position(
            interpolator.GetMyMutableContextFromRoot(self.context), full
        )

    def _body(self, name: str):
        instance = self.plant.GetModelInstanceByName(name)
        return self.plant.get_body(self.plant.GetBodyIndices(instance)[0])  # its one link

    def set_pose(self, name: str, X_WO: RigidTransform) -> None:
        """Puts an object at pose X_WO, at rest and free (awake)."""
        body = self._body(name)
        body.Unlock(self.plant_context)
        self.plant.SetFreeBodyPose(self.plant_context, body, X_WO)
        self.plant.SetVelocities(self.plant_context, body.model_instance(), np.zeros(6))

    def place(self, name: str, placement: ObjectPlacement | None) -> None:
        """Stands an object upright on the table at ``placement``; ``None``: off stage, on
        the floor, held there (locked) until placed again, out of the contact solver's
        way."""
        z = self.scenario.table_top_height
        if placement is None:
            placement, z = self._off_stage(name), 0.0
        self.set_pose(
            name, RigidTransform(RollPitchYaw(0, 0, placement.yaw), [placement.x, placement.y, z])
        )
        if z == 0.0:
            self._body(name).Lock(self.plant_context)

    def poses(self) -> dict[str, RigidTransform]:
        return ObjectPoses(self.workcell, self.context, self.names)

    def status(self) -> Status:
        """The agent's ``status`` output now, by name."""
        return Status.of(
            self.agent.GetOutputPort("status").Eval(self.agent.GetMyContextFromRoot(self.context))
        )

    def advance(self, duration: float, monitor=None) -> bool:
        """Simulates ``duration`` s, or until ``monitor`` (a Simulator monitor) ends it: then
        returns True. Objects at rest sleep and wake at every multiple of CHECK_PERIOD of
        simulated time (``sleeping``), whatever the boundaries of the calls."""
        end = self.context.get_time() + duration
        if monitor is not None:
            self.simulator.set_monitor(monitor)
        try:
            while (t := self.context.get_time()) < end:
                tick = int(np.floor(t / CHECK_PERIOD + 1e-6)) + 1
                status = self.simulator.AdvanceTo(min(end, tick * CHECK_PERIOD))
                self._check_sleepers()
                if status.reason() == SimulatorStatus.ReturnReason.kReachedTerminationCondition:
                    return True
        finally:
            if monitor is not None:
                self.simulator.clear_monitor()
        return False

    def _check_sleepers(self) -> None:
        """Wakes and puts to sleep (``SleepingObjects.update``) once at each multiple of
        CHECK_PERIOD the simulation stands at."""
        tick = self.context.get_time() / CHECK_PERIOD
        if self.sleeping is None or abs(tick - round(tick)) > 1e-6 or round(tick) == self._tick:
            return
        self._tick = round(tick)
        query = self._query.Eval(self.workcell.GetMyContextFromRoot(self.context))
        self.sleeping.update(self.plant_context, query)

    def run_until_status_changes(self, timeout: float) -> Status:
        """Simulates until the agent completes an edge, passes a sync point or finishes."""
        before = self.status()

        port = self.agent.GetOutputPort("status")

        def monitor(context):
            now = Status.of(port.Eval(self.agent.GetMyContextFromRoot(context)))
            if now == before:
                return EventStatus.DidNothing()
            return EventStatus.ReachedTermination(self.agent, "status changed")

        self.advance(timeout, monitor)
        return self.status()

    def memory(self):
        return self.agent.memory(self.agent.GetMyContextFromRoot(self.context))


def _connect_agent(builder: DiagramBuilder, workcell, agent: PpsAgent, scenario: Scenario) -> None:
    """The agent's senses (images, depth, joint angles, the hand's state) and commands."""
    for camera in scenario.cameras:
        builder.Connect(
            workcell.GetOutputPort(f"{camera}.rgb_image"),
            agent.GetInputPort(f"{camera}.rgb_image"),
        )
    for camera in agent.depth_cameras:
        builder.Connect(
            workcell.GetOutputPort(f"{camera}.depth_image"),
            agent.GetInputPort(f"{camera}.depth_image"),
        )
    if agent.depth_cameras:
        builder.Connect(
            workcell.GetOutputPort("gripper.state"), agent.GetInputPort("gripper_state")
        )
    builder.Connect(
        workcell.GetOutputPort(f"{ROBOT}.position_measured"),
        agent.GetInputPort("position_measured"),
    )
    builder.Connect(agent.GetOutputPort("arm_position"), workcell.GetInputPort(f"{ROBOT}.position"))
    builder.Connect(
        agent.GetOutputPort("gripper_opening"), workcell.GetInputPort("gripper.opening")
    )
    builder.Connect(agent.GetOutputPort("ungrasp"), workcell.GetInputPort("gripper.ungrasp"))


_reused: dict[str, object] = {}  # the process's world and what it was built for

# A trial whose simulation diverges (the plant's state turns non-finite: a block tipped onto
# one edge that spins up, or SAP failing to converge) runs again from its start with the
# plant step divided by FINER; its record says so (``plant_step``). Nothing else changes.
FINER = 2
DIVERGED = ("non-finite", "failed to converge")
_step_divisor = [1]
_plant_step = [0.0]  # the plant step of the last trial world started


@contextmanager
def finer_plant_step(divisor: int = FINER) -> Iterator[None]:
    """Trial worlds made inside the block step their plant ``divisor`` times finer."""
    _step_divisor.append(divisor)
    try:
        yield
    finally:
        _step_divisor.pop()


def resimulated_if_diverged(trial):
    """``trial`` (a function returning its record), run again at a finer plant step when
    its simulation diverges (``DIVERGED``); any other error passes on."""

    @functools.wraps(trial)
    def run(*args, **kwargs) -> dict:
        try:
            return trial(*args, **kwargs)
        except RuntimeError as e:
            if not any(words in str(e) for words in DIVERGED):
                raise
        with finer_plant_step():
            record = trial(*args, **kwargs)
            record["plant_step"] = _plant_step[-1]
        return record

    return run


def drop_trial_world() -> None:
    """Lets the process's reused world go (its memory with it); the next trial builds one."""
    _reused.clear()


def trial_world(
    scenario: Scenario,
    graph: PpsGraph,
    knowledge: Knowledge,
    task: Task,
    objects: dict[str, ObjectPlacement | None],
    start_node: int,
) -> TrialWorld:
    """The process's ``TrialWorld`` for ``scenario`` (with ``objects`` among its objects)
    and ``graph``, started for a trial (``TrialWorld.start``). The world is built at the
    first trial and reused while the scenario and graph stay the same; another scenario or
    graph replaces it. A trial watched in Meshcat (``watched_in``) gets a world of its own."""
    extra = {name: ObjectPlacement() for name in objects if name not in scenario.objects}
    if extra:
        scenario = with_objects(scenario, {**scenario.objects, **extra})
    if _step_divisor[-1] != 1:
        scenario = copy.deepcopy(scenario)
        scenario.plant_config.time_step /= _step_divisor[-1]
    _plant_step[-1] = scenario.plant_config.time_step
    if _watcher:
        world = TrialWorld(scenario, graph, _watcher[-1])
    else:
        key = DumpScenario(scenario)
        world = _reused.get("world")
        if world is None or _reused["key"] != key or world.graph is not graph:
            drop_trial_world()  # the old world goes before the new one is built
            world = TrialWorld(scenario, graph)
            _reused.update(world=world, key=key)
    return world.start(knowledge, task, objects, start_node)
