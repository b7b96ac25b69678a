"""The workcell diagram: ports, arm tracking and cameras, with real Drake simulation."""

import numpy as np
import pytest
from helpers import move_linearly
from pydrake.systems.analysis import Simulator

from pps_drake.workcell.scenario import LoadScenario
from pps_drake.workcell.workcell import ROBOT, FixDefaultCommands, GetPlant, MakeWorkcell


def _simulator(scenario):
    workcell = MakeWorkcell(scenario)
    simulator = Simulator(workcell)
    FixDefaultCommands(workcell, simulator.get_mutable_context(), scenario)
    simulator.Initialize()
    return workcell, simulator


def test_exported_ports():
    scenario = LoadScenario("grasp")
    workcell = MakeWorkcell(scenario)
    inputs = {workcell.get_input_port(i).get_name() for i in range(workcell.num_input_ports())}
    outputs = {workcell.get_output_port(i).get_name() for i in range(workcell.num_output_ports())}
    assert inputs == {"baxter.position", "gripper.opening", "gripper.ungrasp"}
    assert {
        "baxter.position_measured",
        "baxter.velocity_estimated",
        "gripper.beam_broken",
        "gripper.state",
        "camera0.rgb_image",
        "camera0.depth_image",
        "camera0.label_image",
    } <= outputs
    assert workcell.GetInputPort("baxter.position").size() == 7


def test_command_of_wrong_size_fails_clearly():
    scenario = LoadScenario("reach")
    workcell = MakeWorkcell(scenario)
    context = workcell.CreateDefaultContext()
    with pytest.raises(RuntimeError, match=r"baxter\.position.*size"):
        workcell.GetInputPort("baxter.position").FixValue(context, np.zeros(3))


def test_arm_reaches_commanded_configuration_and_tracks_interpolation():
    scenario = LoadScenario("reach", overrides="objects: {}")
    workcell, simulator = _simulator(scenario)
    q0 = np.array(scenario.initial_arm_position)
    q1 = q0 + np.array([0.4, 0.2, -0.3, -0.3, 0.5, 0.3, -0.6])
    worst = move_linearly(simulator, workcell, q0, q1, duration=2.0)
    simulator.AdvanceTo(simulator.get_context().get_time() + 0.5)
    measured = workcell.GetOutputPort(f"{ROBOT}.position_measured").Eval(simulator.get_context())
    assert np.abs(measured - q1).max() < np.radians(0.5)
    # Following the commanded linear interpolation: within a few degrees all along.
    assert worst < np.radians(3.0)


def _body_labels(plant, instance_name):
    instance = plant.GetModelInstanceByName(instance_name)
    return {int(i) for i in plant.GetBodyIndices(instance)}


@pytest.mark.parametrize("name", ["reach", "grasp"])
def test_every_camera_sees_the_arm_and_the_objects(name):
    scenario = LoadScenario(name)
    workcell, simulator = _simulator(scenario)
    simulator.AdvanceTo(0.1)
    plant = GetPlant(workcell)
    context = simulator.get_context()
    arm = _body_labels(plant, ROBOT)
    for object_name in scenario.objects:
        thing = _body_labels(plant, object_name)
        for camera in scenario.cameras:
            rgb = np.asarray(workcell.GetOutputPort(f"{camera}.rgb_image").Eval(context).data)
            assert rgb.shape[:2] == (120, 160)
            port = workcell.GetOutputPort(f"{camera}.label_image")
            label = np.asarray(port.Eval(context).data)[..., 0]
            assert np.isin(label, list(arm)).sum() > 100, camera
            assert np.isin(label, list(thing)).sum() > 20, (camera, object_name)
            if scenario.cameras[camera].depth:
                port = workcell.GetOutputPort(f"{camera}.depth_image")
                depth = np.asarray(port.Eval(context).data)
                on_object = depth[..., 0][np.isin(label, list(thing))]
                assert np.all(np.isfinite(on_object)) and 0.5 < np.median(on_object) < 2.5


def test_the_cameras_render_from_their_own_scene_graph_posed_from_the_plant():
    scenario = LoadScenario("reach")
    workcell, simulator = _simulator(scenario)
    assert workcell.GetSubsystemByName("scene_graph").RendererCount() == 0
    assert workcell.GetSubsystemByName("render_scene_graph").RendererCount() == 1
    plant = GetPlant(workcell)
    context = simulator.get_mutable_context()
    name = next(iter(scenario.objects))
    thing = _body_labels(plant, name)
    port = workcell.GetOutputPort("camera0.label_image")
    seen = [np.isin(np.asarray(port.Eval(context).data)[..., 0], list(thing))]
    plant_context = plant.GetMyMutableContextFromRoot(context)
    body = plant.get_body(plant.GetBodyIndices(plant.GetModelInstanceByName(name))[0])
    X_WB = plant.GetFreeBodyPose(plant_context, body)
    X_WB.set_translation(X_WB.translation() + [0.0, 0.1, 0.0])
    plant.SetFreeBodyPose(plant_context, body, X_WB)
    simulator.AdvanceTo(context.get_time() + 0.05)
    seen.append(np.isin(np.asarray(port.Eval(context).data)[..., 0], list(thing)))
    assert seen[0].sum() > 20 and seen[1].sum() > 20
    centres = [np.argwhere(mask).mean(axis=0) for mask in seen]
    assert np.linalg.norm(centres[1] - centres[0]) > 5  # px: the object is drawn where it is
