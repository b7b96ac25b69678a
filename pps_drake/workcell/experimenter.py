"""The experimenter's geometry: forward and inverse kinematics of the robot model.

For people and for judging trials (figures such as the reach paper's Fig. 2, test set-ups,
recording the Learning Graph's poses). The PPS agent never uses any of this.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.solvers import Solve

from pps_drake.workcell import models
from pps_drake.workcell.collision import EDGE_STEP, FeasibilityChecker
from pps_drake.workcell.scenario import ARM_DOF, Scenario, with_objects
from pps_drake.workcell.workcell import finger_positions

FINGERTIP_FRAME = "left_gripper"  # at the fingertips, on the gripper's axis


def robot_plant(scenario: Scenario) -> MultibodyPlant:
    """The robot alone, base welded where the scenario puts it."""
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


def fingertip_positions(plant: MultibodyPlant, qs: np.ndarray) -> np.ndarray:
    """World positions (m) of the fingertips for arm configurations qs (N, 7)."""
    context = plant.CreateDefaultContext()
    frame = plant.GetFrameByName(FINGERTIP_FRAME)
    points = []
    for q in np.atleast_2d(qs):
        plant.SetPositions(context, np.r_[q[:ARM_DOF], finger_positions(1.0)])
        points.append(frame.CalcPoseInWorld(context).translation())
    return np.array(points)


def gripper_down_at(
    plant: MultibodyPlant,
    p_WT,
    q_guess,
    fingers_along=None,
    down_tolerance: float = 0.05,
    along_tolerance: float = 0.6,
    restarts: int = 50,
    seed: int = 0,
) -> np.ndarray:
    """Arm configuration (7) with the fingertips at p_WT (m) and the gripper pointing down
    (within ``down_tolerance`` rad), nearest to ``q_guess``; optionally with the fingers'
    opening direction along ``fingers_along``. Restarts from perturbed guesses where the
    solver stalls; raises RuntimeError when none succeeds."""
    ik = InverseKinematics(plant)
    frame = plant.GetFrameByName(FINGERTIP_FRAME)
    world = plant.world_frame()
    p_WT = np.asarray(p_WT, dtype=float)
    ik.AddPositionConstraint(frame, [0, 0, 0], world, p_WT - 0.002, p_WT + 0.002)
    ik.AddAngleBetweenVectorsConstraint(frame, [0, 0, 1], world, [0, 0, -1], 0, down_tolerance)
    if fingers_along is not None:
        ik.AddAngleBetweenVectorsConstraint(
            frame, [0, 1, 0], world, fingers_along, 0, along_tolerance
        )
    guess = np.r_[np.asarray(q_guess)[:ARM_DOF], finger_positions(1.0)]
    prog = ik.get_mutable_prog()
    prog.AddQuadraticErrorCost(np.eye(len(guess)), guess, ik.q())
    rng = np.random.default_rng(seed)
    for attempt in range(restarts):
        start = guess if attempt == 0 else guess + rng.normal(0, 0.5, len(guess))
        prog.SetInitialGuess(ik.q(), start)
        result = Solve(prog)
        if result.is_success():
            return result.GetSolution(ik.q())[:ARM_DOF]
    raise RuntimeError(f"no arm configuration puts the fingertips at {p_WT} pointing down")


def _checker_with(scenario: Scenario, name: str, placement, edge_step: float = EDGE_STEP):
    """The collision checker of the robot, table and room with object ``name`` alone, welded
    at ``placement``."""
    one = with_objects(scenario, {name: placement})
    return FeasibilityChecker(one, edge_step, objects_welded=True)


def touches_robot(scenario: Scenario, q: np.ndarray, name: str, placement) -> bool:
    """Whether object ``name`` standing at ``placement`` would meet the robot (or anything
    else) with the arm at q: an experimenter does not put an object into the arm."""
    return not _checker_with(scenario, name, placement).config_free(q)


def edges_touching(
    scenario: Scenario,
    q: np.ndarray,
    edges: np.ndarray,
    name: str,
    placement,
    edge_step: float = EDGE_STEP,
) -> np.ndarray:
    """Whether the arm, moving along each edge (i, j) by linear interpolation, meets object
    ``name`` standing at ``placement`` (checked every ``edge_step`` rad; the object held
    still). The experimenter's geometric answer to "could this edge Bump it?", for judging
    how well a graph covers a region; the agent never sees it."""
    checker = _checker_with(scenario, name, placement, edge_step)
    undirected, inverse = np.unique(np.sort(edges, axis=1), axis=0, return_inverse=True)
    free = checker.edges_free(q, undirected)
    return ~free[inverse.reshape(-1)]


def edges_clearance(
    scenario: Scenario,
    q: np.ndarray,
    edges: np.ndarray,
    name: str,
    placement,
    edge_step: float = 0.01,
    influence: float = 0.2,
) -> np.ndarray:
    """Smallest signed distance (m) between the arm and object ``name`` standing at
    ``placement`` along each edge (i, j), checked every ``edge_step`` rad in any joint:
    negative where the move would meet it, ``influence`` where it stays farther. How near
    a move that missed came, for judging what the cameras could have told apart; the agent
    never sees it."""
    checker = _checker_with(scenario, name, placement)
    result = []
    for i, j in np.asarray(edges).reshape(-1, 2):
        steps = max(1, int(np.ceil(np.max(np.abs(q[j] - q[i])) / edge_step)))
        path = q[i] + np.linspace(0.0, 1.0, steps + 1)[:, None] * (q[j] - q[i])
        result.append(checker.clearance(path, name, influence))
    return np.array(result)


def stand_in_views(graph, node: int, radius: float = 4.0) -> dict[str, np.ndarray]:
    """A stand-in object for planning benchmarks and tests: per camera that sees the gripper
    at ``node``, a disc of ``radius`` px at the gripper mask's centre (4 px: about the green
    cube's size in the reach cameras)."""
    views = {}
    for c, percepts in graph.cameras.items():
        mask = percepts.gripper[node].astype(bool)
        disc = np.zeros_like(mask)
        if mask.any():
            rows, cols = np.nonzero(mask)
            yy, xx = np.ogrid[: mask.shape[0], : mask.shape[1]]
            disc = (yy - rows.mean()) ** 2 + (xx - cols.mean()) ** 2 <= radius**2
        views[c] = disc
    return views
