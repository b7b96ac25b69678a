"""The closed-loop final move (``cosine-servo``) on real renders: local Jacobians from a
graph's neighbours, applied look after look, bring the hand to where the camera once saw
it; eq. 4 in one step from the same model lands farther away; ``smooth``'s posture, drawn
towards in the Jacobian's null space, brings the arm nearer it on the same way in."""

import numpy as np
import pytest
from helpers import gripper_down_at, robot_plant
from test_grasp_agent import _percepts

from pps_drake.agent.grasp_planner import GraspPlanner
from pps_drake.agent.servo import SERVO_DONE, SERVO_STEPS
from pps_drake.graph.percepts import PerceptRenderer
from pps_drake.graph.pps_graph import GraphInfo, PpsGraph
from pps_drake.perception.masks import (
    arm_segment,
    background_image,
    finger_vector,
    without_depth_edges,
)
from pps_drake.planning.grasp import scaled, tip_points
from pps_drake.planning.jacobian import jacobian_target, node_jacobian
from pps_drake.workcell.experimenter import fingertip_positions
from pps_drake.workcell.scenario import DumpScenario, LoadScenario

NODES = 16
SPREAD = 0.15  # rad: the graph's nodes around one pose above the table


def _local_graph(scenario, plant, renderer, q_centre, rng):
    """NODES configurations around q_centre, every pair joined, percepts as a build makes
    them (the robot segment against the median image over arm poses all over its range)."""
    low, high = plant.GetPositionLowerLimits()[:7], plant.GetPositionUpperLimits()[:7]
    anywhere = rng.uniform(low, high, (15, 7))
    background = background_image(
        np.stack([renderer.observe(q, 0.1 * k)["camera0"].rgb for k, q in enumerate(anywhere)])
    )
    qs = q_centre + rng.normal(0.0, SPREAD, (NODES, 7))
    views = [renderer.observe(q, 1.0 + k)["camera0"] for k, q in enumerate(qs)]
    fingers = []
    for v in views:
        robot = arm_segment(v.rgb, background, v.gripper) | v.gripper
        f = finger_vector(v.gripper, robot, without_depth_edges(v.depth))
        fingers.append(np.full(3, np.nan) if f is None else f)
    percepts = _percepts(views, np.array(fingers))
    edges = np.array([(i, j) for i in range(NODES) for j in range(NODES) if i != j])
    info = GraphInfo(kind="sampled", seed=0, scenario_yaml=DumpScenario(scenario))
    return PpsGraph(q=qs, edges=edges, cameras={"camera0": percepts}, info=info)


@pytest.fixture(scope="module")
def local():
    """The local graph around one pose above the table, its planner, and what made them."""
    scenario = LoadScenario("grasp")
    scenario.objects = {}
    plant = robot_plant(scenario)
    q_home = np.array(scenario.initial_arm_position)
    q_centre = gripper_down_at(plant, [0.75, 0.45, scenario.table_top_height + 0.12], q_home)
    renderer = PerceptRenderer(scenario)
    rng = np.random.default_rng(4)
    graph = _local_graph(scenario, plant, renderer, q_centre, rng)
    return plant, renderer, q_centre, rng, graph, GraspPlanner(graph, "camera0")


def _servo_to(planner, renderer, q, goal, t0, posture=None) -> tuple[np.ndarray, list[float]]:
    """The agent's loop from q: look, step, until near ``goal`` or out of looks."""
    errors = []
    for k in range(SERVO_STEPS):
        view = renderer.observe(q, t0 + k)["camera0"]
        look = planner.servo(q, view.rgb, view.depth, goal, posture=posture)
        assert look is not None and np.all(np.isfinite(look.q_next))
        errors.append(look.error)
        if look.error < SERVO_DONE:
            break
        q = look.q_next
    return q, errors


def test_looking_after_every_step_brings_the_hand_where_it_was_seen(local):
    plant, renderer, q_centre, rng, graph, planner = local
    assert len(planner.n_j_tips) == NODES  # every node has its local model
    # Where the camera saw the tip half with the arm at q_goal, a configuration off the graph.
    q_goal = q_centre + rng.normal(0.0, SPREAD, 7)
    seen = renderer.observe(q_goal, 50.0)["camera0"]
    goal_look = planner.servo(q_goal, seen.rgb, seen.depth, np.zeros(3))
    goal = goal_look.seen
    start = int(np.argmax(np.linalg.norm(graph.q - q_goal, axis=1)))  # the farthest node
    q, errors = _servo_to(planner, renderer, graph.q[start].copy(), goal, 60.0)
    assert errors[-1] < SERVO_DONE < 0.1 * errors[0]
    # Eq. 4 in one step from the start node, with the same local model, lands farther.
    percepts = graph.cameras["camera0"]
    c_start = scaled(tip_points(percepts.hand_centre[start], percepts.finger[start]), planner.k)
    J = node_jacobian(graph.q, planner.tips, start, planner.neighbours(start))
    once = jacobian_target(graph.q[start], goal - c_start, J)
    tips = fingertip_positions(plant, np.array([q_goal, q, once]))
    # The fingertips end nearer where they were seen than the block's short side (4.5 cm):
    # a 3-D image point leaves the hand's orientation free, and the tip half's centre lies
    # behind the fingertips.
    assert np.linalg.norm(tips[1] - tips[0]) < 0.045
    assert np.linalg.norm(tips[2] - tips[0]) > np.linalg.norm(tips[1] - tips[0])


def test_a_posture_drawn_in_the_null_space_brings_the_arm_nearer_it(local):
    plant, renderer, q_centre, _, graph, planner = local
    rng = np.random.default_rng(9)
    q_goal = q_centre + rng.normal(0.0, SPREAD, 7)
    seen = renderer.observe(q_goal, 80.0)["camera0"]
    goal = planner.servo(q_goal, seen.rgb, seen.depth, np.zeros(3)).seen
    gaps = np.linalg.norm(graph.q - q_goal, axis=1)
    start, posture = graph.q[np.argmax(gaps)], graph.q[np.argmin(gaps)]
    plain, plain_errors = _servo_to(planner, renderer, start.copy(), goal, 90.0)
    drawn, drawn_errors = _servo_to(planner, renderer, start.copy(), goal, 110.0, posture)
    assert drawn_errors[-1] < SERVO_DONE and plain_errors[-1] < SERVO_DONE
    assert np.linalg.norm(drawn - posture) < 0.8 * np.linalg.norm(plain - posture)
