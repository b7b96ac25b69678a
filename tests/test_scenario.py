import copy
import pickle

import pytest

from pps_drake.workcell.scenario import (
    DumpScenario,
    LoadScenario,
    ScenarioError,
    builtin_scenarios,
)


def test_builtin_scenarios_load():
    assert {"reach", "grasp"} <= set(builtin_scenarios())
    reach = LoadScenario("reach")
    assert len(reach.cameras) == 3
    assert all(
        c.width == 160 and c.height == 120 and c.rgb and not c.depth for c in reach.cameras.values()
    )
    grasp = LoadScenario("grasp")
    (camera,) = grasp.cameras.values()
    assert camera.rgb and camera.depth and (camera.width, camera.height) == (160, 120)


def test_overrides_replace_fields_and_keep_the_rest():
    scenario = LoadScenario(
        "reach", overrides="objects: {green_cube: {x: 0.7, y: 0.6}}\nbeam_samples: 5"
    )
    assert scenario.objects["green_cube"].x == 0.7
    assert "yellow_cylinder" in scenario.objects  # maps merge
    assert scenario.beam_samples == 5
    assert len(scenario.cameras) == 3


def test_dump_and_reload_round_trip(tmp_path):
    scenario = LoadScenario("grasp")
    path = tmp_path / "copy.yaml"
    path.write_text(DumpScenario(scenario))
    again = LoadScenario(str(path))
    assert DumpScenario(again) == DumpScenario(scenario)


def test_a_scenario_pickles_for_a_worker_process_with_its_objects_in_order():
    """Drake's config structs do not pickle; a Scenario does, as its YAML text, and arrives
    with its objects and cameras in the file's order (which the text sorts)."""
    scenario = LoadScenario("reach", overrides="objects: {green_cube: {x: 0.7}}")
    assert list(scenario.objects) != sorted(scenario.objects)  # the file's order, not sorted
    again = pickle.loads(pickle.dumps(scenario))
    assert DumpScenario(again) == DumpScenario(scenario)
    assert list(again.objects) == list(scenario.objects)
    assert list(again.cameras) == list(scenario.cameras)
    assert again.objects == scenario.objects  # exactly, to the last bit
    copied = copy.deepcopy(scenario)  # still field by field, not through the text
    assert copied.cameras["camera0"] is not scenario.cameras["camera0"]
    assert DumpScenario(copied) == DumpScenario(scenario)
    assert list(copied.objects) == list(scenario.objects)


@pytest.mark.parametrize(
    "text, words",
    [
        ("objects: {red_block: {xx: 1.0}}", ["objects.red_block.xx", "'yaw'"]),
        ("cameras: {camera0: {widht: 160}}", ["cameras.camera0.widht", "'width'"]),
        ("beam_samples: many", ["beam_samples", "'many'", "an integer"]),
        ("arm_control: {kp: [1, 2, x]}", ["arm_control.kp[2]", "a number"]),
        ("arm_control: {finger_kp: -5.0}", ["arm_control.finger_kp", "a positive gain"]),
        ("plant_config: {time_step: 0.05}", ["plant_config.time_step", "at most 0.01 s"]),
        ("table_top_height: -0.2", ["table_top_height", "a height in the room"]),
        ("graph: {sigma: 7.0}", ["graph.sigma", "(0, pi]"]),
        ("initial_arm_position: [0.0, 1.0]", ["initial_arm_position", "7 joint angles"]),
        ("robot_model: package://pps_drake/baxter/missing.urdf", ["robot_model", "missing.urdf"]),
        ("objects: {teapot: {}}", ["objects.teapot.model", "teapot.sdf"]),
    ],
)
def test_malformed_scenario_file_names_file_and_key(tmp_path, text, words):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as error:
        LoadScenario(str(path))
    message = str(error.value)
    assert str(path) in message
    for word in words:
        assert word in message


def test_unknown_scenario_name_lists_the_known_ones():
    with pytest.raises(ScenarioError, match=r"unknown scenario 'kitchen'.*'grasp', 'reach'"):
        LoadScenario("kitchen")


def test_missing_scenario_file():
    with pytest.raises(ScenarioError, match="does not exist"):
        LoadScenario("/nonexistent/scenario.yaml")


def test_numbers_are_read_as_yaml_1_2_reads_them_and_must_be_finite():
    """``4e-3`` is a number (YAML 1.1 wanted a dot in it); ``.nan`` and ``.inf`` are refused
    by key before they reach the simulation."""
    assert LoadScenario("reach", "plant_config: {time_step: 4e-3}").plant_config.time_step == 0.004
    assert LoadScenario("grasp", "graph: {sigma: 3E-1}").graph.sigma == pytest.approx(0.3)
    for value in (".nan", ".inf", "-.inf"):
        with pytest.raises(ScenarioError, match=r"'objects.green_cube.x' .*expected a finite"):
            LoadScenario("reach", f"objects: {{green_cube: {{x: {value}}}}}")
    with pytest.raises(ScenarioError, match="'plant_config.time_step' has value '4e'"):
        LoadScenario("reach", "plant_config: {time_step: 4e}")


def test_a_key_given_twice_is_refused_by_name_and_line(tmp_path):
    path = tmp_path / "twice.yaml"
    path.write_text("objects:\n  green_cube: {x: 0.6, y: 0.3}\n  green_cube: {x: 0.7, y: 0.3}\n")
    with pytest.raises(
        ScenarioError, match=r"twice.yaml: .*'green_cube' is given twice \(line 3\)"
    ):
        LoadScenario(str(path))


@pytest.mark.parametrize(
    "override, key",
    [
        ("{width: 0}", "cameras.camera0.width"),
        ("{focal: !FovDegrees {y: -45.0}}", "cameras.camera0.focal.y"),
        ("{focal: !FocalLength {x: -100.0}}", "cameras.camera0.focal.x"),
        ("{z_near: 3.0, z_far: 1.0}", "cameras.camera0.z_near"),
        ("{clipping_near: 0.0}", "cameras.camera0.clipping_near"),
        ("{width: 100000}", "cameras.camera0.width"),
        ("{X_PB: {translation: [.nan, 0.95, 1.4]}}", "cameras.camera0.X_PB"),
        ("{X_PB: {rotation: !Rpy {deg: [.nan, 0.0, 0.0]}}}", "cameras.camera0.X_PB"),
    ],
)
def test_a_camera_drake_cannot_render_is_refused_by_key(override, key):
    with pytest.raises(ScenarioError, match=rf"grasp.yaml with overrides: key '{key}'"):
        LoadScenario("grasp", f"cameras: {{camera0: {override}}}")


def _brick(folder, links=("brick",), name="my_brick.sdf"):
    """A user's own object model: one box per link, links not named after the file."""
    body = "".join(
        f'<link name="{link}"><inertial><mass>0.1</mass></inertial><collision name="c">'
        f"<geometry><box><size>0.04 0.04 0.04</size></box></geometry></collision></link>"
        for link in links
    )
    path = folder / name
    path.write_text(f'<?xml version="1.0"?><sdf version="1.9"><model name="m">{body}</model></sdf>')
    return path


def test_a_users_model_loads_by_the_paths_a_user_writes(tmp_path, monkeypatch):
    from pps_drake.workcell.workcell import GetPlant, MakeWorkcell

    folder = tmp_path / "mine"
    folder.mkdir()
    model = _brick(folder)
    for written in ("my_brick.sdf", "./my_brick.sdf", str(model), model.as_uri()):
        path = folder / "scenario.yaml"
        path.write_text(
            f"objects: {{brick: {{model: '{written}', x: 0.7, y: 0.4}}}}\n"
            "cameras: {camera0: {name: camera0, width: 160, height: 120}}\n"
        )
        monkeypatch.chdir(tmp_path)  # a relative path is the scenario file's, not the cwd's
        scenario = LoadScenario(str(path))
        assert scenario.objects["brick"].model == model.resolve().as_uri()
    plant = GetPlant(MakeWorkcell(scenario))
    (body,) = plant.GetBodyIndices(plant.GetModelInstanceByName("brick"))
    assert plant.get_body(body).name() == "brick"  # its one link, whatever the file's name
    # On the command line (overrides) a relative path is the working folder's.
    monkeypatch.chdir(folder)
    again = LoadScenario("reach", overrides="objects: {brick: {model: my_brick.sdf}}")
    assert again.objects["brick"].model == model.resolve().as_uri()


@pytest.mark.parametrize(
    "content, words",
    [
        ("<sdf version='1.9'><model name='m'><link name='a'>", ["Drake cannot load it"]),
        ("not xml at all", ["Drake cannot load it"]),
        (None, ["2 links", "['a', 'b']", "one rigid body"]),
    ],
)
def test_a_model_drake_cannot_use_is_refused_with_the_file_and_the_reason(tmp_path, content, words):
    model = _brick(tmp_path, links=("a", "b"), name="bad.sdf")
    if content is not None:
        model.write_text(content)
    path = tmp_path / "scenario.yaml"
    path.write_text("objects: {brick: {model: bad.sdf, x: 0.7, y: 0.4}}")
    with pytest.raises(ScenarioError) as error:
        LoadScenario(str(path))
    message = str(error.value)
    for word in [str(path), "objects.brick.model", str(model), *words]:
        assert word in message, (word, message)


def test_objects_placed_inside_each_other_are_refused_by_their_keys():
    inside = "objects: {green_cube: {x: 0.6, y: 0.3}, red_block: {x: 0.6, y: 0.31}}"
    with pytest.raises(ScenarioError) as error:
        LoadScenario("reach", overrides=inside)
    for word in ("objects.green_cube", "objects.red_block", "inside each other", "0.31"):
        assert word in str(error.value)
    apart = "objects: {green_cube: {x: 0.6, y: 0.3}, red_block: {x: 0.6, y: 0.45}}"
    assert LoadScenario("reach", overrides=apart).objects["red_block"].y == 0.45


@pytest.mark.parametrize(
    "override, key", [("{x: 1.0e+308}", "objects.red_block.x"), ("{y: -7}", "objects.red_block.y")]
)
def test_a_placement_outside_the_room_is_refused_by_key(override, key):
    with pytest.raises(ScenarioError, match=f"'{key}'.*a place in the room"):
        LoadScenario("grasp", overrides=f"objects: {{red_block: {override}}}")
