"""Seeing a logged trial (``pps-drake replay DIR --trial N --html FILE``).

The trial runs again from its log (``experiments.rerun``) with the scene drawn into a
Meshcat and recorded; the agent's chosen path (its nodes' fingertips, by the experimenter's
forward kinematics) and the target are marked; the recording is saved as one HTML file that
a browser plays with no server. What is drawn is the experimenter's view: the agent still
sees only its images and joint angles.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams, Rgba, Sphere
from pydrake.math import RigidTransform

from pps_drake.agent.knowledge import Knowledge
from pps_drake.experiments.rerun import check_record_path, check_rerun, logged_experiment, rerun
from pps_drake.experiments.world import watched_in
from pps_drake.files import write_atomically
from pps_drake.graph.pps_graph import PpsGraph
from pps_drake.workcell.experimenter import fingertip_positions, robot_plant
from pps_drake.workcell.scenario import LoadScenarioText, Scenario

PATH_COLOUR = Rgba(1.0, 0.5, 0.0, 1.0)  # orange: no model of the workcells is
TARGET_COLOUR = Rgba(0.0, 0.85, 0.9, 0.45)  # cyan, translucent
MARKS = "/replay"  # the scene-tree folder of the marks


def chosen_path(record: dict, edges: np.ndarray) -> list[int]:
    """The graph nodes the trial's agent moved through: the plan of a reach or reach-avoid
    trial from its start (its plan is a list of edge rows of ``edges``, (E, 2) node pairs),
    the edge of a babble move, a grasp plan's path and n_f (eq. 4's off-graph final
    configuration is not a node: the path ends at n_p then)."""
    if "edge" in record and "i" in record:
        return [int(record["i"]), int(record["j"])]
    plan = record.get("plan") or []
    if isinstance(plan, dict):  # a grasp trial's
        n_f = plan.get("n_f") if plan.get("q_final") is None else None
        return [int(n) for n in plan.get("path", [])] + ([int(n_f)] if n_f is not None else [])
    steps = [tuple(int(n) for n in edges[int(e)]) for e in plan]
    start = record.get("start_node")
    nodes = [steps[0][0]] if steps else ([] if start is None else [int(start)])
    if start is not None and nodes[0] != int(start):
        nodes.insert(0, int(start))
    return nodes + [j for _, j in steps]


def target_of(record: dict) -> tuple[str, tuple[float, float]] | None:
    """The trial's target (babble's object) and where it was placed (where it ended, for a
    babble move that did not place it), (x, y) m."""
    if "placements" in record and record.get("target") in record["placements"]:
        x, y, *_ = record["placements"][record["target"]]
        return record["target"], (x, y)
    if record.get("object") in (record.get("poses_after") or {}) and not record.get("placed"):
        x, y, *_ = record["poses_after"][record["object"]]
        return record["object"], (x, y)
    for key in ("placement", "placed"):
        if isinstance(record.get(key), list | tuple) and len(record[key]) >= 2:
            x, y, *_ = record[key]
            return str(record.get("object", "target")), (x, y)
    return None


def mark(meshcat: Meshcat, graph: PpsGraph, scenario: Scenario, record: dict) -> None:
    """Draws the chosen path (a line through its nodes' fingertips, a sphere at each) and a
    translucent sphere over the target into ``meshcat`` under ``MARKS``."""
    path = chosen_path(record, graph.edges)
    if path:
        tips = fingertip_positions(robot_plant(scenario), graph.q[path])
        meshcat.SetLine(f"{MARKS}/path", np.asarray(tips.T, order="F"), 4.0, PATH_COLOUR)
        for k, p in enumerate(tips):
            meshcat.SetObject(f"{MARKS}/nodes/{k}", Sphere(0.02), PATH_COLOUR)
            meshcat.SetTransform(f"{MARKS}/nodes/{k}", RigidTransform(p))
    target = target_of(record)
    look_at = tips.mean(axis=0) if path else np.zeros(3)
    if target is not None:
        name, (x, y) = target
        look_at = np.array([x, y, scenario.table_top_height + 0.03])
        meshcat.SetObject(f"{MARKS}/target/{name}", Sphere(0.05), TARGET_COLOUR)
        meshcat.SetTransform(f"{MARKS}/target/{name}", RigidTransform(look_at))
    # The view of the scenario's first camera, a little behind and above it.
    camera = next(iter(scenario.cameras.values())).X_PB.GetDeterministicValue().translation()
    meshcat.SetCameraPose(look_at + 1.1 * (camera - look_at) + [0, 0, 0.25], look_at)


def _offline_meshcat() -> Meshcat:
    """A Meshcat to record into. Its server is never visited (the recording is saved as a
    file), so the URL Drake logs as it starts is held back."""
    drake = logging.getLogger("drake")
    level = drake.level
    drake.setLevel(max(level, logging.WARNING))
    try:
        return Meshcat(MeshcatParams(host="localhost"))
    finally:
        drake.setLevel(level)


def replay(
    graph: PpsGraph,
    out: Path,
    index: int,
    html: Path,
    scenario: Scenario | None = None,
    knowledge: Knowledge | None = None,
) -> tuple[Path, bool]:
    """Runs trial ``index`` of the log in ``out`` again, watched, and writes the recording
    with the marks to ``html`` and the re-run's record beside it (``html`` with ``.json``
    for ``.html``; the experiment's folder is left as it was); returns (the record's file,
    whether it agrees with the logged trial). ``knowledge``: the agent of a ``grasp`` log."""
    name = logged_experiment(out)
    check_rerun(out, index)  # before Meshcat starts
    check_record_path(html.with_suffix(".json"), "--html", html)
    meshcat = _offline_meshcat()
    with watched_in(meshcat):
        path, agree = rerun(
            name, graph, out, index, scenario, knowledge, record_path=html.with_suffix(".json")
        )
    record = json.loads(path.read_text())["record"]
    shown = scenario or LoadScenarioText(graph.info.scenario_yaml, source="graph file scenario")
    mark(meshcat, graph, shown, record)
    write_atomically(html, meshcat.StaticHtml())
    return path, agree
