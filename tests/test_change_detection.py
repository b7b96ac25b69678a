"""An object added to the scene is found by change detection (reach paper §II.C, Fig. 7a),
with image noise on, against the renderer's label image as ground truth."""

import numpy as np
import pytest

from pps_drake.perception.masks import foreground_objects, iou
from pps_drake.workcell.scenario import LoadScenario, ObjectPlacement
from pps_drake.workcell.workcell import FixDefaultCommands, GetPlant, MakeWorkcell

OBJECTS = ["yellow_cylinder", "red_block", "blue_tall_block", "green_cube"]


def _workcell(scenario, time):
    workcell = MakeWorkcell(scenario)
    context = workcell.CreateDefaultContext()
    FixDefaultCommands(workcell, context, scenario)
    context.SetTime(time)
    return workcell, context


@pytest.mark.parametrize("scenario_name", ["reach", "grasp"])
@pytest.mark.parametrize("name", OBJECTS)
def test_added_object_is_found_in_every_camera(scenario_name, name):
    scenario = LoadScenario(scenario_name)
    assert scenario.image_noise.enabled
    scenario.objects = {}
    empty, empty_context = _workcell(scenario, 0.0)
    stored = {
        c: empty.GetOutputPort(f"{c}.rgb_image").Eval(empty_context).data for c in scenario.cameras
    }

    scenario.objects = {name: ObjectPlacement(x=0.68, y=0.32, yaw=0.4)}
    workcell, context = _workcell(scenario, 1.0)
    label = int(GetPlant(workcell).GetBodyByName(name).index())
    for camera in scenario.cameras:
        image = workcell.GetOutputPort(f"{camera}.rgb_image").Eval(context).data
        truth = workcell.GetOutputPort(f"{camera}.label_image").Eval(context).data[..., 0] == label
        assert truth.sum() > 20, f"{name} not in view of {camera}"
        found = foreground_objects(image, stored[camera], threshold=40.0, min_area=10)
        assert len(found) == 1, camera
        assert iou(found[0], truth) >= 0.9, camera
        assert not np.array_equal(image, stored[camera])
