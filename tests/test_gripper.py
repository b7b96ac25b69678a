"""Break beam, Palmar reflex, grasping and pushing, judged by ground truth from the plant."""

import numpy as np
import pytest
from helpers import (
    PAD_CENTRE_BEHIND_TIP,
    gripper_down_at,
    move_linearly,
    robot_fingertips,
    robot_plant,
)
from pydrake.systems.analysis import Simulator

from pps_drake.workcell.ground_truth import ObjectPoses, PoseChange
from pps_drake.workcell.scenario import LoadScenario, ObjectPlacement
from pps_drake.workcell.workcell import FixDefaultCommands, MakeWorkcell

CUBE_XY = (0.75, 0.55)
CUBE_SIDE = 0.035


def _setup(objects: dict[str, tuple[float, float]]):
    """The grasp scenario with only ``objects`` (name -> x, y) on the table."""
    scenario = LoadScenario("grasp")
    scenario.objects = {name: ObjectPlacement(x=x, y=y) for name, (x, y) in objects.items()}
    workcell = MakeWorkcell(scenario)
    simulator = Simulator(workcell)
    FixDefaultCommands(workcell, simulator.get_mutable_context(), scenario)
    simulator.Initialize()
    return scenario, workcell, simulator


def _outputs(workcell, context):
    beam = workcell.GetOutputPort("gripper.beam_broken").Eval(context)[0]
    opening, closed = workcell.GetOutputPort("gripper.state").Eval(context)
    return beam, opening, closed


def test_reflex_grasp_lifts_object_and_ungrasp_leaves_it_behind():
    scenario, workcell, simulator = _setup({"green_cube": CUBE_XY})
    context = simulator.get_mutable_context()
    plant = robot_plant(scenario)
    table = scenario.table_top_height
    centre = table + CUBE_SIDE / 2
    q_home = np.array(scenario.initial_arm_position)
    q_above = gripper_down_at(plant, [*CUBE_XY, centre + 0.15], q_home)
    # Fingertips low enough that the beam (behind the tips) crosses the cube near its centre.
    q_down = gripper_down_at(plant, [*CUBE_XY, centre - PAD_CENTRE_BEHIND_TIP + 0.005], q_above)
    q_up = gripper_down_at(plant, [*CUBE_XY, centre + 0.2], q_above)

    move_linearly(simulator, workcell, q_home, q_above, 1.5)
    simulator.AdvanceTo(context.get_time() + 0.2)
    assert _outputs(workcell, context) == (0.0, pytest.approx(1.0, abs=0.02), 0.0)
    X_before = ObjectPoses(workcell, context, ["green_cube"])["green_cube"]

    move_linearly(simulator, workcell, q_above, q_down, 1.0)
    simulator.AdvanceTo(context.get_time() + 0.4)
    beam, opening, closed = _outputs(workcell, context)
    assert beam == 1.0 and closed == 1.0
    # Closed on the cube: the fingers stop at its width, not at their closed stop.
    assert 0.1 < opening < 0.9

    move_linearly(simulator, workcell, q_down, q_up, 1.0)
    simulator.AdvanceTo(context.get_time() + 0.3)
    X_lifted = ObjectPoses(workcell, context, ["green_cube"])["green_cube"]
    assert X_lifted.translation()[2] - X_before.translation()[2] > 0.15
    assert _outputs(workcell, context)[2] == 1.0  # still held: the command was "open" all along

    workcell.GetInputPort("gripper.ungrasp").FixValue(context, [1.0])
    simulator.AdvanceTo(context.get_time() + 1.0)
    beam, opening, closed = _outputs(workcell, context)
    assert closed == 0.0 and opening > 0.95 and beam == 0.0
    q_higher = gripper_down_at(plant, [*CUBE_XY, centre + 0.3], q_up)
    move_linearly(simulator, workcell, q_up, q_higher, 0.5)
    X_dropped = ObjectPoses(workcell, context, ["green_cube"])["green_cube"]
    assert X_dropped.translation()[2] < table + CUBE_SIDE + 0.01  # back on the table


def test_sweeping_through_a_standing_object_moves_it():
    scenario, workcell, simulator = _setup({"blue_tall_block": (0.75, 0.55)})
    context = simulator.get_mutable_context()
    plant = robot_plant(scenario)
    height = scenario.table_top_height + 0.09
    q_home = np.array(scenario.initial_arm_position)
    # Through the block by turning the shoulder's vertical axis (s0): a level arc.
    q_through = gripper_down_at(plant, [0.75, 0.55, height], q_home)
    q_start, q_end = q_through.copy(), q_through.copy()
    q_start[0] -= 0.3
    q_end[0] += 0.3
    p_start = robot_fingertips(plant, q_start)
    q_above_start = gripper_down_at(plant, p_start + [0, 0, 0.2], q_start)
    move_linearly(simulator, workcell, q_home, q_above_start, 1.5)
    move_linearly(simulator, workcell, q_above_start, q_start, 1.0)
    X_before = ObjectPoses(workcell, context, ["blue_tall_block"])["blue_tall_block"]
    move_linearly(simulator, workcell, q_start, q_end, 1.0)
    simulator.AdvanceTo(context.get_time() + 0.5)
    X_after = ObjectPoses(workcell, context, ["blue_tall_block"])["blue_tall_block"]
    distance, angle = PoseChange(X_before, X_after)
    assert distance > 0.02 or angle > np.radians(20)


def test_beam_stays_clear_when_nothing_is_between_the_fingers():
    scenario, workcell, simulator = _setup({})
    context = simulator.get_mutable_context()
    simulator.AdvanceTo(0.5)
    assert _outputs(workcell, context)[0] == 0.0
    workcell.GetInputPort("gripper.opening").FixValue(context, [0.0])
    simulator.AdvanceTo(1.0)
    beam, opening, closed = _outputs(workcell, context)
    assert beam == 0.0 and closed == 0.0 and opening < 0.05
