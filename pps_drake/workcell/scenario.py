"""Scenario: everything that defines one workcell, as typed data loaded from YAML.

A scenario names the robot, table and room models, the tabletop objects and where they
stand, the cameras (Drake ``CameraConfig`` entries), the plant settings and the arm and
gripper control gains. Named scenarios live in ``pps_drake/scenarios/*.yaml``; any field can
be overridden with a YAML data string (``LoadScenario("reach", overrides="...")``).

Camera poses and object placements are scenario data for the renderer and the experimenter;
the PPS agent never reads them.
"""

# No "from __future__ import annotations": yaml_load_typed reads real field types.

import copy
import dataclasses
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.sensors import CameraConfig
from pydrake.visualization import VisualizationConfig

from pps_drake.workcell.models import as_url, resolve_model_url
from pps_drake.workcell.scenario_checks import (
    ScenarioError,
    TagTolerantLoader,
    check_arm_position,
    check_camera,
    check_model,
    check_node,
    check_noise_and_contact,
    schema_problem,
    shown,
    yaml_problem,
)

SCENARIO_DIR = Path(__file__).parents[1] / "scenarios"  # pps_drake/scenarios
ARM_DOF = 7


@dataclass
class ObjectPlacement:
    """A free tabletop object standing upright on the table.

    ``x``, ``y`` (m) are the world position of the object's base centre; ``yaw`` (rad) its
    rotation about the vertical. ``model`` defaults to ``package://pps_drake/objects/NAME.sdf``
    for the object named NAME in ``Scenario.objects``.
    """

    x: float = 0.75
    y: float = 0.5
    yaw: float = 0.0
    model: str = ""


@dataclass
class ArmControl:
    """Joint-space PD gains of the plant's actuators (N·m/rad, N·m·s/rad; fingers N/m, N·s/m).

    The arm tracks a commanded configuration through Drake's implicit PD actuators, which
    SAP integrates stably at stiff gains; the commanded velocity is the discrete derivative
    of the command, so a commanded linear interpolation is followed closely.
    """

    kp: list[float] = field(
        default_factory=lambda: [800.0, 800.0, 400.0, 400.0, 100.0, 100.0, 60.0]
    )
    kd: list[float] = field(default_factory=lambda: [80.0, 80.0, 40.0, 40.0, 10.0, 10.0, 6.0])
    finger_kp: float = 400.0
    finger_kd: float = 20.0


@dataclass
class ImageNoiseConfig:
    """Noise added to every rendered image.

    ``rgb_sigma``: per-pixel, per-channel Gaussian noise (intensity units, 0–255).
    ``brightness_jitter``: standard deviation of a per-frame gain on all channels (fraction).
    ``depth_sigma``: per-pixel Gaussian depth noise (m). ``depth_dropout``: fraction of
    pixels per frame that return no depth (0, as a structured-light camera reports it).
    The noise of a frame is a pure function of (``seed``, camera, simulation time), so the
    same run gives the same images however often a port is evaluated.
    """

    enabled: bool = True
    rgb_sigma: float = 3.0
    brightness_jitter: float = 0.015
    depth_sigma: float = 0.002
    depth_dropout: float = 0.01
    seed: int = 0


@dataclass
class GraphDefaults:
    """The sampled PPS Graph of this scenario's paper: what ``build-graph --kind sampled``
    builds unless its flags say otherwise (``graph.build.BuildSettings``)."""

    nodes: int = 1001
    k: int = 5  # nearest neighbours per node (reach paper §II.A)
    # rad; > 0 joins the nodes closer than this instead of the k nearest (grasp paper §II.A)
    radius: float = 0.0
    sampling: str = "uniform"  # one of graph.build.SAMPLING
    sigma: float = 0.35  # rad: natural-near-surface's babbling step around each posture
    swept: str = "exact"  # "exact", "hull" or "none" (a graph planned from node percepts alone)


@dataclass
class Scenario:
    """One workcell: models, objects, cameras and simulation settings."""

    robot_model: str = "package://pps_drake/baxter/baxter.urdf"
    table_model: str = "package://pps_drake/table/table.sdf"
    room_model: str = "package://pps_drake/room/room.sdf"
    # Height of Baxter's base frame above the floor (m); the table top is at 0.75 m.
    robot_base_height: float = 0.93
    table_position: list[float] = field(default_factory=lambda: [0.8, 0.45])
    table_top_height: float = 0.75
    objects: dict[str, ObjectPlacement] = field(default_factory=dict)
    cameras: dict[str, CameraConfig] = field(default_factory=dict)
    # SAP: the PD actuators and contact are solved implicitly and the convex formulation
    # stays stable for stiff pushing and grasping; hydroelastic contact gives objects area
    # contact on the table and between the finger pads. The step is 4 ms: paired trials at
    # 2 and 4 ms agree (docs/speed.md); at 5 ms a tall block tipped onto one edge once
    # spun up to a non-finite state, and a trial that diverges at 4 ms runs again at 2 ms
    # (``experiments.world.resimulated_if_diverged``).
    plant_config: MultibodyPlantConfig = field(
        default_factory=lambda: MultibodyPlantConfig(
            time_step=0.004,
            discrete_contact_approximation="sap",
            contact_model="hydroelastic_with_fallback",
        )
    )
    # Objects at rest far from anything moving sleep (are locked) until something comes
    # near (``pps_drake.workcell.sleeping``): a saving of the simulation's, like its time step.
    sleeping: bool = True
    arm_control: ArmControl = field(default_factory=ArmControl)
    # Left arm configuration at the start (rad): s0, s1, e0, e1, w0, w1, w2; the gripper
    # points down about 0.3 m above the table, clear of objects placed on it.
    initial_arm_position: list[float] = field(
        default_factory=lambda: [-0.1, -0.95, 0.13, 1.26, -0.03, 1.25, 0.0]
    )
    initial_gripper_opening: float = 1.0
    # Break-beam sample points along the segment between the fingertip pads.
    beam_samples: int = 12
    image_noise: ImageNoiseConfig = field(default_factory=ImageNoiseConfig)
    visualization: VisualizationConfig = field(default_factory=VisualizationConfig)
    graph: GraphDefaults = field(default_factory=GraphDefaults)

    def __reduce__(self):
        """Pickled as its YAML text (``DumpScenario``) and the order of its objects and
        cameras, which the text sorts: Drake's config structs (``CameraConfig``,
        ``MultibodyPlantConfig``, ...) do not pickle, and a worker process receives its
        scenario so (``experiments.parallel``)."""
        return _unpickled, (DumpScenario(self), list(self.objects), list(self.cameras))

    def __deepcopy__(self, memo: dict) -> "Scenario":
        """Field by field, as ``copy.deepcopy`` copies a dataclass (not through
        ``__reduce__``'s text)."""
        copied = Scenario.__new__(Scenario)
        memo[id(self)] = copied
        copied.__dict__.update(copy.deepcopy(self.__dict__, memo))
        return copied


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped in ``pps_drake/scenarios``."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def _scenario_file(name_or_path: str) -> Path:
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml"):
        if not path.is_file():
            raise ScenarioError(f"scenario file {path} does not exist")
        return path
    builtin = SCENARIO_DIR / f"{name_or_path}.yaml"
    if not builtin.is_file():
        raise ScenarioError(
            f"unknown scenario {name_or_path!r}: expected one of {builtin_scenarios()} "
            "or a path to a .yaml file"
        )
    return builtin


def _load(source: str, *, data: str | None, filename: Path | None, defaults: Scenario) -> Scenario:
    try:
        text = data if data is not None else filename.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise ScenarioError(
            f"{source}: not UTF-8 text (byte {e.start}); save it as UTF-8"
        ) from None
    try:
        parsed = yaml.load(text, Loader=TagTolerantLoader)
    except yaml.YAMLError as e:
        raise ScenarioError(f"{source}: not valid YAML: {yaml_problem(e)}") from None
    except RecursionError:
        raise ScenarioError(f"{source}: nested too deeply to be a scenario") from None
    if parsed is None:  # nothing but blanks and comments
        if data is None:
            raise ScenarioError(
                f"{source}: holds no keys, so no scenario; a scenario file gives the "
                f"workcell's keys, as {SCENARIO_DIR / 'reach.yaml'} does"
            )
        return copy.deepcopy(defaults)  # overrides of nothing
    check_node(parsed, Scenario, "", source)
    try:
        return yaml_load_typed(
            schema=Scenario,
            data=data,
            filename=str(filename) if filename else None,
            defaults=defaults,
            retain_map_defaults=True,
        )
    except (RuntimeError, TypeError, ValueError) as e:
        raise ScenarioError(f"{source}: {schema_problem(e)}") from None


def LoadScenario(name_or_path: str, overrides: str | None = None) -> Scenario:
    """Loads a built-in scenario by name (``reach``, ``grasp``) or a YAML file by path.

    ``overrides`` is YAML text applied on top, e.g. ``"objects: {green_cube: {x: 0.7}}"``.
    Raises ScenarioError naming the file, the offending key and what was expected.
    """
    path = _scenario_file(name_or_path)
    scenario = _load(str(path), data=None, filename=path, defaults=Scenario())
    _model_urls(scenario, path.parent)  # a file's models are found beside it
    if overrides:
        scenario = _load("scenario overrides", data=overrides, filename=None, defaults=scenario)
        _model_urls(scenario, Path.cwd())  # the command line's, from where it runs
    ValidateScenario(scenario, source=f"{path} with overrides" if overrides else str(path))
    return scenario


def _unpickled(text: str, objects: list[str], cameras: list[str]) -> Scenario:
    """A pickled scenario (``Scenario.__reduce__``): its text, with its objects and cameras
    in their order again. It was checked when it was loaded, and is not checked again."""
    scenario = _load("a pickled scenario", data=text, filename=None, defaults=Scenario())
    scenario.objects = {name: scenario.objects[name] for name in objects}
    scenario.cameras = {name: scenario.cameras[name] for name in cameras}
    return scenario


def LoadScenarioText(text: str, source: str = "scenario text") -> Scenario:
    """A scenario from YAML text (as ``DumpScenario`` writes it), e.g. in a worker process."""
    scenario = _load(source, data=text, filename=None, defaults=Scenario())
    ValidateScenario(scenario, source=source)
    return scenario


# Names the workcell gives its own models (``workcell.WorkcellDirectives``), and Drake's own
# model instances: an object cannot take one.
RESERVED_NAMES = ("baxter", "table", "room", "world", "WorldModelInstance", "DefaultModelInstance")
# A camera's or object's name is part of file names (``camera0_color.png``), HDF5 keys
# (``camera0/rgb``) and Drake's scoped names (``red_block::red_block``): letters, digits,
# ``_``, ``.`` and ``-``, not first.
NAME = re.compile(r"\w[\w.-]*")
MAX_NAME_BYTES = 200

ROOM = ((-1.0, 3.5), (-1.5, 3.3))  # m: x and y within the room's walls and floor (data/room)
ROOM_HEIGHT = 3.0  # m: the room's walls (data/room)
# s: the longest plant step accepted; at 5 ms a tall block tipped onto an edge once spun up to
# a non-finite state (the default is 4 ms, and a diverged trial runs again at 2 ms).
MAX_TIME_STEP = 0.01


def ValidateScenario(scenario: Scenario, source: str = "scenario") -> None:
    """Checks values the YAML schema cannot: sizes, ranges and that model files exist."""

    def fail(key: str, value, expected: str):
        raise ScenarioError(f"{source}: key {key!r} has value {shown(value)}; expected {expected}")

    for kind, names in (("objects", scenario.objects), ("cameras", scenario.cameras)):
        for name in names:
            if not (isinstance(name, str) and NAME.fullmatch(name)):
                raise ScenarioError(
                    f"{source}: key '{kind}.{name}': {name!r} cannot name a file or a graph "
                    "entry; use letters, digits, '_', '.' and '-' (not first) only"
                )
            if len(name.encode()) > MAX_NAME_BYTES:
                raise ScenarioError(
                    f"{source}: key '{kind}.{name[:40]}...': a name of {len(name.encode())} "
                    f"bytes; at most {MAX_NAME_BYTES}, for it begins file names "
                    "(camera0_depth_view.png) that a folder holds in 255"
                )
    for name in scenario.objects:
        if name in RESERVED_NAMES:
            raise ScenarioError(
                f"{source}: key 'objects.{name}': the workcell has its own model named {name!r}; "
                "give the object another name"
            )
    for key in ("robot_model", "table_model", "room_model"):
        check_model(getattr(scenario, key), key, source)
    for name, placement in scenario.objects.items():
        url = placement.model or default_object_model(name)
        check_model(url, f"objects.{name}.model", source, one_body=True)
    for name, placement in scenario.objects.items():
        for axis, (low, high) in zip("xy", ROOM, strict=True):
            value = getattr(placement, axis)
            if not low <= value <= high:
                fail(f"objects.{name}.{axis}", value, f"a place in the room, {low} to {high} m")
    if len(scenario.objects) > 1:
        for a, b, depth in _overlaps(scenario):
            pa, pb = scenario.objects[a], scenario.objects[b]
            raise ScenarioError(
                f"{source}: keys 'objects.{a}' and 'objects.{b}' place them inside each other "
                f"(at x, y = {pa.x:g}, {pa.y:g} and {pb.x:g}, {pb.y:g}; {100 * depth:.1f} cm "
                "deep); expected objects apart"
            )
    if len(scenario.initial_arm_position) != ARM_DOF:
        fail("initial_arm_position", scenario.initial_arm_position, f"{ARM_DOF} joint angles")
    check_arm_position(scenario.initial_arm_position, resolve_model_url(scenario.robot_model), fail)
    for key in ("kp", "kd"):
        gains = getattr(scenario.arm_control, key)
        if len(gains) != ARM_DOF or min(gains) <= 0:
            fail(f"arm_control.{key}", gains, f"{ARM_DOF} positive gains")
    for key in ("finger_kp", "finger_kd"):
        gain = getattr(scenario.arm_control, key)
        if not gain > 0:
            fail(f"arm_control.{key}", gain, "a positive gain")
    if not 0.0 <= scenario.initial_gripper_opening <= 1.0:
        fail("initial_gripper_opening", scenario.initial_gripper_opening, "a number in [0, 1]")
    if len(scenario.table_position) != 2:
        fail("table_position", scenario.table_position, "[x, y] in metres")
    for axis, value, (low, high) in zip("xy", scenario.table_position, ROOM, strict=True):
        if not low <= value <= high:
            fail(f"table_position ({axis})", value, f"a place in the room, {low} to {high} m")
    check_noise_and_contact(scenario.image_noise, scenario.plant_config, fail)
    if scenario.beam_samples < 2:
        fail("beam_samples", scenario.beam_samples, "at least 2")
    for name, camera in scenario.cameras.items():
        if camera.name != name:
            fail(f"cameras.{name}.name", camera.name, f"the camera's key {name!r}")
        if not (camera.rgb or camera.depth):
            fail(f"cameras.{name}", "rgb: false, depth: false", "a camera with rgb or depth")
        check_camera(camera, f"cameras.{name}", fail)
    if scenario.graph.nodes < 2:
        fail("graph.nodes", scenario.graph.nodes, "at least 2")
    if scenario.graph.k < 1:
        fail("graph.k", scenario.graph.k, "at least 1")
    if not scenario.graph.radius >= 0:
        fail("graph.radius", scenario.graph.radius, "0 (k nearest neighbours) or a radius > 0 rad")
    if not 0 < scenario.plant_config.time_step <= MAX_TIME_STEP:
        fail(
            "plant_config.time_step",
            scenario.plant_config.time_step,
            f"a discrete plant's step, above 0 and at most {MAX_TIME_STEP} s",
        )
    for key in ("robot_base_height", "table_top_height"):
        if not 0 < getattr(scenario, key) < ROOM_HEIGHT:
            fail(key, getattr(scenario, key), f"a height in the room, 0 to {ROOM_HEIGHT} m")
    if not 0 < scenario.graph.sigma <= math.pi:
        fail("graph.sigma", scenario.graph.sigma, "a babbling step in (0, pi] rad")
    if not scenario.cameras:
        raise ScenarioError(
            f"{source}: key 'cameras' has no camera; the agent perceives through cameras: "
            f"add at least one, as {SCENARIO_DIR / 'reach.yaml'} does"
        )


def default_object_model(name: str) -> str:
    return f"package://pps_drake/objects/{name}.sdf"


def with_objects(scenario: Scenario, placements: dict[str, ObjectPlacement]) -> Scenario:
    """A copy of ``scenario`` holding only ``placements``; each object keeps the model the
    scenario gives it (a user's own, say) unless its placement names one."""
    out = copy.deepcopy(scenario)
    models = {name: p.model for name, p in scenario.objects.items()}
    out.objects = {
        name: dataclasses.replace(p, model=p.model or models.get(name, ""))
        for name, p in placements.items()
    }
    return out


def _overlaps(scenario: Scenario) -> list[tuple[str, str, float]]:
    """Pairs of the scenario's objects that interpenetrate where they stand (on the table
    top at their placements), with the depth (m): their models alone in a plant of their
    own, Drake's point-pair query."""
    from pydrake.math import RigidTransform, RollPitchYaw
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlant
    from pydrake.systems.framework import DiagramBuilder

    from pps_drake.workcell.models import add_package

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.0), builder)
    parser = Parser(plant)
    parser.SetAutoRenaming(True)  # two objects may share a model file
    add_package(parser.package_map())
    for name, p in scenario.objects.items():
        (instance,) = parser.AddModels(url=p.model or default_object_model(name))
        plant.RenameModelInstance(instance, name)
        body = plant.get_body(plant.GetBodyIndices(instance)[0])
        X = RigidTransform(RollPitchYaw(0, 0, p.yaw), [p.x, p.y, scenario.table_top_height])
        plant.SetDefaultFloatingBaseBodyPose(body, X)
    plant.Finalize()
    diagram = builder.Build()
    context = scene_graph.GetMyContextFromRoot(diagram.CreateDefaultContext())
    query = scene_graph.get_query_output_port().Eval(context)
    inspector = query.inspector()

    def owner(geometry) -> str:
        body = plant.GetBodyFromFrameId(inspector.GetFrameId(geometry))
        return plant.GetModelInstanceName(body.model_instance())

    found = {}
    for pair in query.ComputePointPairPenetration():
        a, b = sorted((owner(pair.id_A), owner(pair.id_B)))
        if a != b:
            found[a, b] = max(found.get((a, b), 0.0), pair.depth)
    return [(a, b, depth) for (a, b), depth in sorted(found.items())]


def _model_urls(scenario: Scenario, base: Path) -> None:
    """Every model the scenario names as a URL Drake loads (``models.as_url``), in place."""
    for key in ("robot_model", "table_model", "room_model"):
        setattr(scenario, key, as_url(getattr(scenario, key), base))
    for placement in scenario.objects.values():
        if placement.model:
            placement.model = as_url(placement.model, base)


def DumpScenario(scenario: Scenario) -> str:
    """The scenario as YAML text: how a scenario travels to a file or a worker process."""
    return yaml_dump_typed(scenario)
