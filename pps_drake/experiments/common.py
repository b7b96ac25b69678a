"""What the experiments share: object placement on the table region under the Learning
Graph, running one edge traversal at a time with ground truth, and the agent file."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pps_drake.experiments.results import ExperimentError, pose_to_list
from pps_drake.experiments.world import TrialWorld, moved, trial_scenario
from pps_drake.graph import learning_graph
from pps_drake.graph.pps_graph import PpsGraph
from pps_drake.workcell.experimenter import fingertip_positions, robot_plant, touches_robot
from pps_drake.workcell.scenario import ObjectPlacement, Scenario

KEEP_CLEAR = 0.08  # m: a new placement keeps this far (horizontally) from the fingertips
EDGE_TIMEOUT = 30.0  # s of simulated time for one edge traversal


@dataclass
class Setting:
    """The scenario and graph of a run, and the table region objects are placed in."""

    scenario: Scenario
    graph: PpsGraph
    lower: np.ndarray  # (x, y) m
    upper: np.ndarray
    home: int  # start node n_1


def setting_for(graph: PpsGraph, scenario: Scenario | None = None) -> Setting:
    """The grid "enclosed by the projection of the Learning Graph onto the table's surface"
    (§II.F) is where objects go, whichever graph the agent uses. The objects are those of
    ``scenario`` (the experiment's), else of the scenario the graph was built in
    (``trial_scenario``)."""
    scenario = trial_scenario(graph, scenario)
    plant = robot_plant(scenario)
    q_learning, _ = learning_graph.load()
    tips = fingertip_positions(plant, q_learning)[:, :2]
    if graph.info.kind == "learning":
        home = 0
    else:
        # n_1 of a sampled graph: the node nearest the Learning Graph's n_1 in joint space,
        # within the graph's largest component (so that a plan from it can reach).
        home = graph.nearest_connected_node(q_learning[0])
    return Setting(scenario, graph, tips.min(axis=0), tips.max(axis=0), home)


def experiment_objects(setting: Setting, least: int = 1) -> tuple[str, ...]:
    """The names of the objects the experiment places, in the scenario's order; at least
    ``least`` of them."""
    names = tuple(setting.scenario.objects)
    if len(names) < least:
        raise ExperimentError(
            f"the scenario has {len(names)} object(s) {list(names)}; this experiment places "
            f"{least} at once: list them under 'objects' in the scenario file"
        )
    return names


def random_placement(
    setting: Setting,
    rng: np.random.Generator,
    avoid=(),
    name: str | None = None,
    node: int | None = None,
) -> ObjectPlacement:
    """Uniform (x, y) in the region and θ in [0, 2π), clear of the points in ``avoid`` and,
    for object ``name``, clear of the robot standing at ``node`` (default n_1;
    ``touches_robot``): a placement into the arm would be knocked by its first move,
    whatever the agent does."""
    q = setting.graph.q[setting.home if node is None else node]
    for _ in range(1000):
        x, y = rng.uniform(setting.lower, setting.upper)
        if any(np.hypot(x - p[0], y - p[1]) <= KEEP_CLEAR for p in avoid):
            continue
        placement = ObjectPlacement(x=float(x), y=float(y), yaw=float(rng.uniform(0, 2 * np.pi)))
        if name is None or not touches_robot(setting.scenario, q, name, placement):
            return placement
    raise RuntimeError("no clear placement found")


def fingertips_xy(setting: Setting, node: int) -> np.ndarray:
    return fingertip_positions(robot_plant(setting.scenario), setting.graph.q[node])[0, :2]


def run_edges(world: TrialWorld, count: int | None = None) -> list[dict]:
    """Runs until the agent has completed ``count`` edges or finished its task, recording
    each edge's ground truth: whether each object moved along it (§II.F, Fig. 8)."""
    edges: list[dict] = []
    before = world.poses()
    while True:
        previous = world.status()
        status = world.run_until_status_changes(EDGE_TIMEOUT)
        log = world.memory().log
        while len(log) > len(edges):
            after = world.poses()
            record = log[len(edges)]
            edges.append(
                {
                    "edge": record.edge,
                    "i": record.i,
                    "j": record.j,
                    "features": record.features,
                    "d": record.d,
                    "ious": record.ious,
                    "ious_after": record.ious_after,
                    "perceived_bump": record.bumped,
                    "moved": [bool(moved(before[n], after[n])) for n in world.names],
                    "poses_after": {n: pose_to_list(after[n]) for n in world.names},
                    "t_start": record.t_start,  # simulated seconds
                    "t_end": record.t_end,
                }
            )
            before = after
        if status.done or (count is not None and len(edges) >= count):
            return edges
        if status == previous:
            raise ExperimentError(
                f"the agent made no progress in {EDGE_TIMEOUT} s of simulated time: an edge "
                "the arm did not finish (the graph's edges may be too long to travel: build "
                "one with more nodes or a smaller --radius)"
            )
