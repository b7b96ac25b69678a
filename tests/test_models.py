"""The Baxter model: the reference URDF's facts survive the conversion to Drake."""

import importlib.util
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from pydrake.geometry import SceneGraph
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from pps_drake.workcell import models
from pps_drake.workcell.workcell import ARM_JOINTS, FINGER_JOINTS, FINGER_TRAVEL

REPO = Path(__file__).resolve().parents[1]
REFERENCE = REPO.parent / "shared" / "reference" / "baxter_description"
MODEL = REPO / "pps_drake" / "data" / "baxter" / "baxter.urdf"


def _load_tool():
    spec = importlib.util.spec_from_file_location(
        "make_baxter_model", REPO / "tools" / "make_baxter_model.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.skipif(not REFERENCE.is_dir(), reason="reference Baxter description not present")
def test_committed_model_is_what_the_generator_writes():
    assert _load_tool().make_model(REFERENCE) == MODEL.read_text()


def _plant():
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.001)
    parser = Parser(plant)
    models.add_package(parser.package_map())
    parser.AddModels(url="package://pps_drake/baxter/baxter.urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base"))
    plant.Finalize()
    return builder.Build(), plant, scene_graph


def test_agent_dofs_are_the_left_arm_and_both_fingers():
    _, plant, _ = _plant()
    assert plant.num_positions() == 9
    assert plant.num_actuators() == 9
    for name in ARM_JOINTS:
        assert plant.GetJointByName(name).type_name() == "revolute"
    for name in FINGER_JOINTS:
        joint = plant.GetJointByName(name)
        assert joint.type_name() == "prismatic"
        travel = joint.position_upper_limits()[0] - joint.position_lower_limits()[0]
        assert travel == pytest.approx(FINGER_TRAVEL)


@pytest.mark.skipif(not REFERENCE.is_dir(), reason="reference Baxter description not present")
def test_limits_and_masses_match_the_reference_urdf():
    _, plant, _ = _plant()
    reference = ET.parse(REFERENCE / "baxter.urdf").getroot()
    for joint in reference.iter("joint"):
        if joint.get("name") in ARM_JOINTS:
            limit = joint.find("limit")
            ours = plant.GetJointByName(joint.get("name"))
            assert ours.position_lower_limits()[0] == pytest.approx(float(limit.get("lower")))
            assert ours.position_upper_limits()[0] == pytest.approx(float(limit.get("upper")))
    for link in reference.iter("link"):
        mass = link.find("inertial/mass")
        if link.get("name").startswith("left_") and mass is not None:
            body = plant.GetBodyByName(link.get("name"))
            assert body.default_mass() == pytest.approx(float(mass.get("value")))


def test_srdf_filters_leave_random_configurations_collision_free():
    diagram, plant, scene_graph = _plant()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    sg_context = scene_graph.GetMyContextFromRoot(context)
    rng = np.random.default_rng(0)
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    free = 0
    for _ in range(200):
        plant.SetPositions(plant_context, rng.uniform(lower, upper))
        query = scene_graph.get_query_output_port().Eval(sg_context)
        free += not query.HasCollisions()
    # Without the SRDF filters adjacent primitives overlap and no sample is collision free.
    assert free > 20
    plant.SetPositions(plant_context, np.zeros(9))
    assert not scene_graph.get_query_output_port().Eval(sg_context).HasCollisions()
    assert isinstance(scene_graph, SceneGraph)


def test_a_built_wheel_ships_the_models_and_scenarios(tmp_path):
    """``pip install .`` (not editable) installs a wheel: it must hold every model file the
    scenarios name (package://pps_drake/...) and the scenarios themselves. Built from a copy
    of the tree: a build in the checkout leaves build/ there, whose files a later wheel of
    the checkout would ship too, a module since moved or removed among them."""
    import shutil
    import subprocess
    import sys
    import zipfile

    source = tmp_path / "source"
    ignore = shutil.ignore_patterns(".git", ".venv", "__pycache__", "*.egg-info", "build", "out")
    shutil.copytree(REPO, source, ignore=ignore)
    result = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q"]
        + ["-w", str(tmp_path), str(source)],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stderr
    (wheel,) = tmp_path.glob("pps_drake-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    data = REPO / "pps_drake" / "data"
    shipped = {str(p.relative_to(REPO)) for p in data.rglob("*") if p.is_file()}
    assert shipped and shipped <= names
    assert {"pps_drake/scenarios/reach.yaml", "pps_drake/scenarios/grasp.yaml"} <= names
