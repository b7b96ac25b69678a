"""MakeWorkcell: the simulated Baxter workcell as one Drake diagram (reach paper Fig. 1).

The diagram holds the plant (Baxter, table, room and the scenario's objects), the arm's
joint-space command path, the gripper's break-beam sensor and Palmar reflex, and one
RgbdSensor per camera. Its exported ports:

========================== ====== ==========================================================
port                       size   meaning
========================== ====== ==========================================================
``baxter.position``        in 7   commanded left-arm configuration (rad)
``gripper.opening``        in 1   commanded gripper opening in [0, 1] (1 = fully open)
``gripper.ungrasp``        in 1   > 0.5 releases a reflex grasp (unconnected = 0)
``baxter.position_measured`` 7    measured left-arm joint angles (rad)
``baxter.velocity_estimated`` 7   measured left-arm joint velocities (rad/s)
``gripper.beam_broken``    1      [1.] while something crosses the beam between the fingertips
``gripper.state``          2      [measured opening in [0, 1], 1. while the reflex holds]
``gripper.opening_measured`` 1    the measured opening alone (the fingers' proprioception)
``{camera}.rgb_image``            colour image (rgb cameras)
``{camera}.depth_image``          depth image, 32-bit float metres (depth cameras)
``{camera}.label_image``          renderer label image (label cameras), for the experimenter
``query_object``                  SceneGraph's query object (collision checks, experimenter)
========================== ====== ==========================================================

Cameras render only when one of their image ports is evaluated, from a SceneGraph of their
own (``_add_render_scene``), so a plant step does not move the renderer's geometry; the
plant's SceneGraph (``query_object``) has no renderer. Colour and depth images carry the
scenario's ``image_noise``; label images are exact (they are for the experimenter).
"""

from __future__ import annotations

import numpy as np
from pydrake.common.schema import Rotation, Transform
from pydrake.geometry import MakeRenderEngineVtk, Meshcat, RenderEngineVtkParams, Role, SceneGraph
from pydrake.lcm import DrakeLcm
from pydrake.math import RollPitchYaw
from pydrake.multibody.parsing import (
    AddModel,
    AddWeld,
    ModelDirective,
    ModelDirectives,
    Parser,
    ProcessModelDirectives,
)
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex, PdControllerGains
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.lcm import LcmBuses
from pydrake.systems.primitives import (
    MatrixGain,
    Multiplexer,
    PassThrough,
    StateInterpolatorWithDiscreteDerivative,
)
from pydrake.systems.rendering import MultibodyPositionToGeometryPose
from pydrake.systems.sensors import RgbdSensor
from pydrake.visualization import ApplyVisualizationConfig

from pps_drake.workcell import models
from pps_drake.workcell.break_beam import BreakBeam
from pps_drake.workcell.image_noise import ImageNoise
from pps_drake.workcell.palmar_reflex import PalmarReflex
from pps_drake.workcell.scenario import ARM_DOF, Scenario, default_object_model
from pps_drake.workcell.scenario_checks import ARM_JOINTS

ROBOT = "baxter"
FINGER_JOINTS = ("l_gripper_l_finger_joint", "l_gripper_r_finger_joint")
FINGER_TRAVEL = 0.020833  # m per finger, from the Baxter URDF
GRIPPER_BODIES = (
    "left_gripper_base_link",
    "l_gripper_l_finger",
    "l_gripper_r_finger",
    "l_gripper_l_finger_tip",
    "l_gripper_r_finger_tip",
    "left_gripper",
)
# Beam emitter/receiver: 1 mm in front of each pad's inner face, at the pad's centre, in the
# pad body frame (pad boxes: centre (0, ∓0.0045, -0.015), 6.5 mm thick, in the URDF).
P_PAD_BEAM = {
    "l_gripper_l_finger_tip": [0.0, -0.0088, -0.015],
    "l_gripper_r_finger_tip": [0.0, 0.0088, -0.015],
}
REFLEX_PERIOD = 0.005  # s: the reflex's longest sampling period (``reflex_period``)


def reflex_period(time_step: float) -> float:
    """The reflex samples the beam at the longest multiple of the plant step up to
    REFLEX_PERIOD, so that its updates fall on plant steps and add no steps of their own."""
    return time_step * max(1, int(REFLEX_PERIOD / time_step + 1e-9))


def WorkcellDirectives(
    scenario: Scenario, include_objects: bool = True, weld_objects: bool = False
) -> ModelDirectives:
    """Model directives for the robot (base welded at its height), table, room and, unless
    ``include_objects`` is false, the scenario's objects at their placements (free bodies, or
    welded there with ``weld_objects``)."""

    def weld(child: str, xyz) -> ModelDirective:
        return ModelDirective(
            add_weld=AddWeld(parent="world", child=child, X_PC=Transform(translation=xyz))
        )

    x_table, y_table = scenario.table_position
    directives = [
        ModelDirective(add_model=AddModel(name=ROBOT, file=scenario.robot_model)),
        weld(f"{ROBOT}::base", [0.0, 0.0, scenario.robot_base_height]),
        ModelDirective(add_model=AddModel(name="table", file=scenario.table_model)),
        weld("table::table", [x_table, y_table, 0.0]),
        ModelDirective(add_model=AddModel(name="room", file=scenario.room_model)),
        weld("room::room", [0.0, 0.0, 0.0]),
    ]
    for name, placement in scenario.objects.items() if include_objects else ():
        parser_model = placement.model or default_object_model(name)
        X_WO = Transform(
            base_frame="world",
            translation=[placement.x, placement.y, scenario.table_top_height],
            rotation=Rotation(RollPitchYaw(0.0, 0.0, placement.yaw)),
        )
        body = _single_body_name(parser_model)
        if weld_objects:
            directives.append(ModelDirective(add_model=AddModel(name=name, file=parser_model)))
            X_WO.base_frame = None
            directives.append(
                ModelDirective(add_weld=AddWeld(parent="world", child=f"{name}::{body}", X_PC=X_WO))
            )
            continue
        directives.append(
            ModelDirective(
                add_model=AddModel(
                    name=name, file=parser_model, default_free_body_pose={body: X_WO}
                )
            )
        )
    return ModelDirectives(directives=directives)


def _single_body_name(model_url: str) -> str:
    """An object model's one link (``ValidateScenario`` has checked that it has one)."""
    return models.model_bodies(model_url)[0]


def _configure_robot(plant: MultibodyPlant, robot: ModelInstanceIndex, scenario: Scenario) -> None:
    """PD gains on the actuators; no gravity on the robot.

    Baxter's own controller compensates gravity (its shoulder also has a spring), and the
    URDF's effort limits (50 N·m at the shoulder) are below the arm's static load, so the
    simulated arm, like the real one, is gravity compensated. Objects keep gravity.
    """
    plant.set_gravity_enabled(robot, False)
    gains = scenario.arm_control
    for i, joint in enumerate(ARM_JOINTS):
        actuator = plant.GetJointActuatorByName(f"{joint}_motor", robot)
        actuator.set_controller_gains(PdControllerGains(p=gains.kp[i], d=gains.kd[i]))
    for joint in FINGER_JOINTS:
        actuator = plant.GetJointActuatorByName(f"{joint}_motor", robot)
        actuator.set_controller_gains(PdControllerGains(p=gains.finger_kp, d=gains.finger_kd))


def finger_positions(opening: float) -> np.ndarray:
    """Finger joint positions (m) for an opening in [0, 1]; the fingers move symmetrically."""
    return np.array([FINGER_TRAVEL, -FINGER_TRAVEL]) * opening


def _add_models(plant: MultibodyPlant, scenario: Scenario) -> None:
    """Parses the scenario's ``WorkcellDirectives`` into ``plant`` (not finalized). An
    object with no collision geometry (a mark painted on the table) floats where it is
    placed, its gravity off: nothing can touch it to move it."""
    parser = Parser(plant)
    models.add_package(parser.package_map())
    ProcessModelDirectives(WorkcellDirectives(scenario), plant, parser)
    for name in scenario.objects:
        instance = plant.GetModelInstanceByName(name)
        bodies = [plant.get_body(i) for i in plant.GetBodyIndices(instance)]
        if not any(plant.GetCollisionGeometriesForBody(body) for body in bodies):
            plant.set_gravity_enabled(instance, False)


def _add_render_scene(builder: DiagramBuilder, plant: MultibodyPlant, scenario: Scenario):
    """A SceneGraph of the cameras' own, posed from the plant's state through a copy of the
    plant that is never stepped.

    SceneGraph moves every renderer's geometry whenever it updates poses, and the plant's
    contact queries update them at every step: a renderer in the plant's SceneGraph costs
    about 0.2-0.4 ms a step whether or not a camera looks. In a SceneGraph of their own the
    cameras' geometry is posed only when an image is evaluated. The copy is parsed from the
    same directives, so its bodies, geometries and render labels are the plant's.
    """
    scene_graph = builder.AddNamedSystem("render_scene_graph", SceneGraph())
    mirror = MultibodyPlant(0.0)
    mirror.RegisterAsSourceForSceneGraph(scene_graph)
    _add_models(mirror, scenario)
    mirror.Finalize()
    poses = builder.AddNamedSystem(
        "render_poses", MultibodyPositionToGeometryPose(mirror, input_multibody_state=True)
    )
    builder.Connect(plant.get_state_output_port(), poses.get_input_port())
    builder.Connect(
        poses.get_output_port(), scene_graph.get_source_pose_port(mirror.get_source_id())
    )
    return scene_graph


def _add_cameras(builder: DiagramBuilder, plant: MultibodyPlant, scenario: Scenario):
    if not scenario.cameras:
        return
    scene_graph = _add_render_scene(builder, plant, scenario)
    for name, config in scenario.cameras.items():
        renderer = config.renderer_name
        if not scene_graph.HasRenderer(renderer):
            params = RenderEngineVtkParams(default_clear_color=config.background.rgba[:3])
            scene_graph.AddRenderer(renderer, MakeRenderEngineVtk(params))
        color_camera, depth_camera = config.MakeCameras()
        parent = scene_graph.world_frame_id()
        X_PB = config.X_PB.GetDeterministicValue()
        sensor = builder.AddNamedSystem(
            f"{name}", RgbdSensor(parent, X_PB, color_camera, depth_camera)
        )
        builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
        rgb, depth = sensor.color_image_output_port(), sensor.depth_image_32F_output_port()
        if scenario.image_noise.enabled:
            noise = builder.AddNamedSystem(
                f"{name}_noise",
                ImageNoise(scenario.image_noise, name, config.width, config.height, config.depth),
            )
            builder.Connect(rgb, noise.GetInputPort("rgb_image"))
            rgb = noise.GetOutputPort("rgb_image")
            if config.depth:
                builder.Connect(depth, noise.GetInputPort("depth_image"))
                depth = noise.GetOutputPort("depth_image")
        if config.rgb:
            builder.ExportOutput(rgb, f"{name}.rgb_image")
        if config.depth:
            builder.ExportOutput(depth, f"{name}.depth_image")
        if config.label:
            builder.ExportOutput(sensor.label_image_output_port(), f"{name}.label_image")


def MakeWorkcell(scenario: Scenario, meshcat: Meshcat | None = None) -> Diagram:
    """Builds the workcell diagram of ``scenario`` (see the module docstring for its ports)."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(scenario.plant_config, builder)
    _add_models(plant, scenario)
    robot = plant.GetModelInstanceByName(ROBOT)
    _configure_robot(plant, robot, scenario)
    plant.Finalize()
    q0 = np.concatenate(
        [scenario.initial_arm_position, finger_positions(scenario.initial_gripper_opening)]
    )
    plant.SetDefaultPositions(robot, q0)

    # Command path: [arm (7), gripper opening (1)] -> finger positions -> desired state.
    arm_command = builder.AddNamedSystem("arm_command", PassThrough(ARM_DOF))
    reflex = builder.AddNamedSystem(
        "palmar_reflex", PalmarReflex(reflex_period(scenario.plant_config.time_step))
    )
    mux = builder.AddNamedSystem("command_mux", Multiplexer([ARM_DOF, 1]))
    to_joints = np.zeros((ARM_DOF + 2, ARM_DOF + 1))
    to_joints[:ARM_DOF, :ARM_DOF] = np.eye(ARM_DOF)
    to_joints[ARM_DOF:, ARM_DOF] = finger_positions(1.0)
    joints = builder.AddNamedSystem("command_to_joints", MatrixGain(to_joints))
    interpolator = builder.AddNamedSystem(
        "desired_state",
        StateInterpolatorWithDiscreteDerivative(
            ARM_DOF + 2, scenario.plant_config.time_step, suppress_initial_transient=True
        ),
    )
    builder.Connect(arm_command.get_output_port(), mux.get_input_port(0))
    builder.Connect(reflex.GetOutputPort("opening"), mux.get_input_port(1))
    builder.Connect(mux.get_output_port(), joints.get_input_port())
    builder.Connect(joints.get_output_port(), interpolator.get_input_port())
    builder.Connect(interpolator.get_output_port(), plant.get_desired_state_input_port(robot))
    builder.ExportInput(arm_command.get_input_port(), f"{ROBOT}.position")
    builder.ExportInput(reflex.GetInputPort("opening_command"), "gripper.opening")
    builder.ExportInput(reflex.GetInputPort("ungrasp"), "gripper.ungrasp")

    # Break beam between the fingertip pads feeds the reflex.
    inspector = scene_graph.model_inspector()
    gripper_geometries = set()
    for body_name in GRIPPER_BODIES:
        frame = plant.GetBodyFrameIdOrThrow(plant.GetBodyByName(body_name, robot).index())
        gripper_geometries.update(inspector.GetGeometries(frame, Role.kProximity))
    (left, p_LE), (right, p_RE) = P_PAD_BEAM.items()
    beam = builder.AddNamedSystem(
        "break_beam",
        BreakBeam(
            plant,
            plant.GetBodyByName(left, robot),
            np.array(p_LE),
            plant.GetBodyByName(right, robot),
            np.array(p_RE),
            gripper_geometries,
            scenario.beam_samples,
        ),
    )
    builder.Connect(scene_graph.get_query_output_port(), beam.get_geometry_query_input_port())
    builder.Connect(beam.get_output_port(), reflex.GetInputPort("beam_broken"))
    builder.ExportOutput(beam.get_output_port(), "gripper.beam_broken")

    # Measurements.
    nq = plant.num_positions(robot)
    select = np.zeros((ARM_DOF, 2 * nq))
    select[:, :ARM_DOF] = np.eye(ARM_DOF)
    position = builder.AddNamedSystem("position_measured", MatrixGain(select))
    select_v = np.zeros((ARM_DOF, 2 * nq))
    select_v[:, nq : nq + ARM_DOF] = np.eye(ARM_DOF)
    velocity = builder.AddNamedSystem("velocity_estimated", MatrixGain(select_v))
    opening = np.zeros((1, 2 * nq))
    opening[0, ARM_DOF : ARM_DOF + 2] = [0.5 / FINGER_TRAVEL, -0.5 / FINGER_TRAVEL]
    opening_measured = builder.AddNamedSystem("opening_measured", MatrixGain(opening))
    gripper_state = builder.AddNamedSystem("gripper_state", Multiplexer([1, 1]))
    for system in (position, velocity, opening_measured):
        builder.Connect(plant.get_state_output_port(robot), system.get_input_port())
    builder.Connect(opening_measured.get_output_port(), gripper_state.get_input_port(0))
    builder.Connect(reflex.GetOutputPort("closed"), gripper_state.get_input_port(1))
    builder.ExportOutput(position.get_output_port(), f"{ROBOT}.position_measured")
    builder.ExportOutput(velocity.get_output_port(), f"{ROBOT}.velocity_estimated")
    builder.ExportOutput(gripper_state.get_output_port(), "gripper.state")
    builder.ExportOutput(opening_measured.get_output_port(), "gripper.opening_measured")
    builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")

    _add_cameras(builder, plant, scenario)
    if meshcat is not None:
        buses = LcmBuses()
        buses.Add("default", DrakeLcm("memq://null"))
        ApplyVisualizationConfig(scenario.visualization, builder, lcm_buses=buses, meshcat=meshcat)
    diagram = builder.Build()
    diagram.set_name("workcell")
    return diagram


def FixDefaultCommands(workcell: Diagram, context, scenario: Scenario) -> None:
    """Holds the arm at the scenario's initial configuration and the gripper at its initial
    opening, for use without an agent (tests, notebooks, scripted motion)."""
    workcell.GetInputPort(f"{ROBOT}.position").FixValue(context, scenario.initial_arm_position)
    workcell.GetInputPort("gripper.opening").FixValue(context, [scenario.initial_gripper_opening])
    workcell.GetInputPort("gripper.ungrasp").FixValue(context, [0.0])


def GetPlant(workcell: Diagram) -> MultibodyPlant:
    return workcell.GetSubsystemByName("plant")
