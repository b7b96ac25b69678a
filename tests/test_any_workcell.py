"""A workcell a user writes, other camera poses and an object the package does not ship,
runs the experiments with no code change: they take their objects from the scenario."""

import json
import subprocess
import sys

import numpy as np
import pytest

from pps_drake.experiments.common import experiment_objects, setting_for
from pps_drake.graph.store import load_graph
from pps_drake.workcell.scenario import (
    DumpScenario,
    LoadScenario,
    LoadScenarioText,
    ObjectPlacement,
)

BOX = """<?xml version="1.0"?>
<sdf version="1.9">
  <model name="orange_box">
    <link name="orange_box">
      <inertial><pose>0 0 0.03 0 0 0</pose><mass>0.12</mass>
        <inertia><ixx>1e-4</ixx><iyy>1e-4</iyy><izz>1e-4</izz>
          <ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial>
      <visual name="visual"><pose>0 0 0.03 0 0 0</pose>
        <geometry><box><size>0.045 0.08 0.06</size></box></geometry>
        <material><diffuse>0.95 0.55 0.1 1</diffuse></material></visual>
      <collision name="collision"><pose>0 0 0.03 0 0 0</pose>
        <geometry><box><size>0.043 0.078 0.058</size></box></geometry></collision>
    </link>
  </model>
</sdf>
"""


def _user_scenario(tmp_path, base: str, objects: dict) -> str:
    """``base``'s scenario written to a file of the user's, its cameras moved 5 cm and
    ``objects`` in place of its own."""
    (tmp_path / "orange_box.sdf").write_text(BOX)
    scenario = LoadScenario(base)
    for camera in scenario.cameras.values():
        camera.X_PB.translation = camera.X_PB.translation + [-0.05, 0.05, 0.0]
    scenario.objects = objects
    path = tmp_path / f"{base}_user.yaml"
    path.write_text(DumpScenario(scenario))
    return str(path)


def _run(*args, cwd):
    result = subprocess.run(
        [sys.executable, "-m", "pps_drake.cli", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=900,
        cwd=cwd,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return result.stdout


def _experiment(name, scenario, graph, out, cwd, *more):
    """``pps-drake experiment NAME`` in the user's scenario with a fresh agent file."""
    _run(
        "experiment",
        name,
        "--scenario",
        scenario,
        "--graph",
        graph,
        "--agent",
        "agent.json",
        *more,
        "--out",
        out,
        cwd=cwd,
    )


def _box(tmp_path, x=0.7, y=0.4):
    return ObjectPlacement(x=x, y=y, yaw=0.2, model=f"file://{tmp_path}/orange_box.sdf")


@pytest.mark.slow
def test_the_grasp_chain_places_the_users_object_seen_by_moved_cameras(tmp_path):
    scenario = _user_scenario(tmp_path, "grasp", {"orange_box": _box(tmp_path)})
    graph = tmp_path / "g.h5"
    _run(
        "build-graph",
        "--scenario",
        scenario,
        "--nodes",
        300,
        "--seed",
        2,
        "--out",
        graph,
        cwd=tmp_path,
    )
    _experiment(
        "grasp-reach",
        scenario,
        graph,
        "practice",
        tmp_path,
        "--trials",
        3,
        "--workers",
        1,
        "--seed",
        1,
    )
    records = [json.loads(line) for line in (tmp_path / "practice/trials.jsonl").open()][1:]
    assert len(records) == 3
    for record in records:
        assert record["target_pixels"] > 20  # the agent saw it by change from the empty table
        if "pose_start" in record["truth"]:  # the experimenter judged the box from the plant
            start = record["truth"]["pose_start"]
            assert (
                np.hypot(start[0] - record["placement"][0], start[1] - record["placement"][1])
                < 0.01
            )
    built = LoadScenarioText(load_graph(graph).info.scenario_yaml)
    assert np.allclose(built.cameras["camera0"].X_PB.translation, [1.35, 1.0, 1.4])


@pytest.mark.slow
def test_the_reach_experiments_take_their_objects_from_the_scenario(tmp_path):
    objects = {"orange_box": _box(tmp_path), "green_cube": ObjectPlacement(x=0.6, y=0.7)}
    scenario = _user_scenario(tmp_path, "reach", objects)
    graph = tmp_path / "learning.h5"
    _run("build-graph", "--scenario", scenario, "--kind", "learning", "--out", graph, cwd=tmp_path)
    setting = setting_for(load_graph(graph), LoadScenario(scenario))
    assert set(experiment_objects(setting, least=2)) == {"orange_box", "green_cube"}
    _experiment("babble", scenario, graph, "babble", tmp_path, "--trials", 2, "--seed", 0)
    lines = (tmp_path / "babble/trials.jsonl").read_text().splitlines()
    assert json.loads(lines[0])["header"]["object"] in objects and len(lines) == 3


def test_a_trial_runs_in_the_graphs_workcell_with_the_experiments_objects(learning_graph_file):
    from pps_drake.experiments.grasp_trial import grasp_setting
    from pps_drake.workcell.workcell import GetPlant, MakeWorkcell

    graph = load_graph(learning_graph_file)
    built = LoadScenarioText(graph.info.scenario_yaml)
    experiment = LoadScenario(
        "reach",
        "plant_config: {time_step: 0.003}\ncameras: {camera0: {width: 80, height: 60}}\n"
        "objects: {green_cube: {x: 0.7, y: 0.4}}",
    )
    assert experiment.cameras["camera0"].width == 80 != built.cameras["camera0"].width
    for setting in (setting_for(graph, experiment), grasp_setting(graph, experiment)):
        assert setting.scenario.plant_config.time_step == built.plant_config.time_step != 0.003
        assert setting.scenario.cameras["camera0"].width == built.cameras["camera0"].width
        assert setting.scenario.objects == experiment.objects != built.objects
        plant = GetPlant(MakeWorkcell(setting.scenario))
        assert plant.time_step() == built.plant_config.time_step
