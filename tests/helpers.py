"""Experimenter tools for tests: inverse kinematics on a robot-only plant and scripted moves.

The tests play the experimenter, who may use geometry; the agent never does.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.solvers import Solve
from pydrake.systems.analysis import Simulator

from pps_drake import models
from pps_drake.scenario import Scenario
from pps_drake.workcell import ARM_DOF, ROBOT, finger_positions

# The left_gripper frame sits at the fingertips; the beam and the pad centres are this far
# behind it along the gripper axis (m).
PAD_CENTRE_BEHIND_TIP = 0.015


def robot_plant(scenario: Scenario) -> MultibodyPlant:
    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    models.add_package(parser.package_map())
    parser.AddModels(url=scenario.robot_model)
    plant.WeldFrames(
        plant.world_frame(),
        plant.GetFrameByName("base"),
        RigidTransform([0.0, 0.0, scenario.robot_base_height]),
    )
    plant.Finalize()
    return plant


def gripper_down_at(plant: MultibodyPlant, p_WT, q_guess, yaw_axis=None) -> np.ndarray:
    """Arm configuration (7) with the fingertips at p_WT (m), the gripper pointing down."""
    ik = InverseKinematics(plant)
    frame = plant.GetFrameByName("left_gripper")
    p_WT = np.asarray(p_WT, dtype=float)
    ik.AddPositionConstraint(frame, [0, 0, 0], plant.world_frame(), p_WT - 0.002, p_WT + 0.002)
    ik.AddAngleBetweenVectorsConstraint(frame, [0, 0, 1], plant.world_frame(), [0, 0, -1], 0, 0.05)
    if yaw_axis is not None:
        ik.AddAngleBetweenVectorsConstraint(
            frame, [0, 1, 0], plant.world_frame(), yaw_axis, 0, 0.05
        )
    q = ik.q()
    q0 = np.r_[q_guess, finger_positions(1.0)]
    ik.get_mutable_prog().AddQuadraticErrorCost(np.eye(len(q0)), q0, q)
    ik.get_mutable_prog().SetInitialGuess(q, q0)
    result = Solve(ik.prog())
    assert result.is_success(), f"no IK solution for fingertips at {p_WT}"
    return result.GetSolution(q)[:ARM_DOF]


def robot_fingertips(plant: MultibodyPlant, q) -> np.ndarray:
    """World position (m) of the fingertips (the left_gripper frame) at arm configuration q."""
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, np.r_[q, finger_positions(1.0)])
    return plant.GetFrameByName("left_gripper").CalcPoseInWorld(context).translation()


def move_linearly(simulator: Simulator, workcell, qa, qb, duration: float, dt: float = 0.02):
    """Commands the linear joint-space interpolation qa -> qb over ``duration`` seconds and
    returns the largest tracking error seen (rad) against the interpolated command."""
    context = simulator.get_mutable_context()
    command = workcell.GetInputPort(f"{ROBOT}.position")
    measured = workcell.GetOutputPort(f"{ROBOT}.position_measured")
    qa, qb = np.asarray(qa), np.asarray(qb)
    t0 = context.get_time()
    steps = max(1, int(round(duration / dt)))
    worst = 0.0
    for k in range(1, steps + 1):
        target = qa + (qb - qa) * k / steps
        command.FixValue(context, target)
        simulator.AdvanceTo(t0 + k * duration / steps)
        worst = max(worst, float(np.abs(measured.Eval(context) - target).max()))
    return worst
