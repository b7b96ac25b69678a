"""Test helpers: scripted moves of the simulated arm (the tests play the experimenter)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.analysis import Simulator

from pps_drake.workcell.experimenter import fingertip_positions, gripper_down_at, robot_plant  # noqa: F401
from pps_drake.workcell.workcell import ROBOT

# The left_gripper frame sits at the fingertips; the beam and the pad centres are this far
# behind it along the gripper axis (m).
PAD_CENTRE_BEHIND_TIP = 0.015


def robot_fingertips(plant, q) -> np.ndarray:
    return fingertip_positions(plant, q)[0]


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


def save_grasp_chain(scenario, path) -> None:
    """A three-node grasp graph of ``scenario`` (home, above the test block's place, down at
    it), rendered as a build renders its nodes, saved to ``path``: a grasp graph whose
    trials plan, in seconds (a sampled one takes minutes)."""
    from test_grasp_agent import BLOCK_HEIGHT, BLOCK_XY, _chain_graph

    from pps_drake.graph.store import save_graph

    plant = robot_plant(scenario)
    centre = scenario.table_top_height + BLOCK_HEIGHT / 2
    across = {"fingers_along": [1, 0, 0], "along_tolerance": 0.05}
    q_home = np.array(scenario.initial_arm_position)
    q_above = gripper_down_at(plant, [*BLOCK_XY, centre + 0.15], q_home, **across)
    q_down = gripper_down_at(
        plant, [*BLOCK_XY, centre + 0.015 - PAD_CENTRE_BEHIND_TIP], q_above, **across
    )
    save_graph(_chain_graph(scenario, [q_home, q_above, q_down]), path)
