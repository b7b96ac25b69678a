import pytest

from pps_drake.scenario import (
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


@pytest.mark.parametrize(
    "text, words",
    [
        ("objects: {red_block: {xx: 1.0}}", ["objects.red_block.xx", "'yaw'"]),
        ("cameras: {camera0: {widht: 160}}", ["cameras.camera0.widht", "'width'"]),
        ("beam_samples: many", ["beam_samples", "'many'", "an integer"]),
        ("arm_control: {kp: [1, 2, x]}", ["arm_control.kp[2]", "a number"]),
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
    ],
)
def test_a_camera_drake_cannot_render_is_refused_by_key(override, key):
    with pytest.raises(ScenarioError, match=rf"grasp.yaml with overrides: key '{key}'"):
        LoadScenario("grasp", f"cameras: {{camera0: {override}}}")
