"""The workcell's collision checker: Drake's ``SceneGraphCollisionChecker`` on a model of
the robot, table and room (and, for the experimenter, objects welded where they stand).

The physical robot tested random joint vectors for feasibility with MoveIt (reach paper
§II.A, Experiment 1); here this checker does it while a PPS Graph is built
(``graph.sampling``), and the experimenter uses it to judge set-ups and edges
(``workcell.experimenter``). The agent never sees it.
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.parsing import ProcessModelDirectives
from pydrake.planning import RobotDiagramBuilder, SceneGraphCollisionChecker

from pps_drake.workcell import models
from pps_drake.workcell.scenario import ARM_DOF, Scenario
from pps_drake.workcell.workcell import ROBOT, WorkcellDirectives, finger_positions

EDGE_STEP = 0.05  # rad between configurations checked along an edge


class FeasibilityChecker:
    """Collision checks of arm configurations (7 joint angles, gripper open)."""

    def __init__(
        self, scenario: Scenario, edge_step: float = EDGE_STEP, objects_welded: bool = False
    ):
        """Robot, table and room; with ``objects_welded`` also the scenario's objects, welded
        at their placements (for the experimenter's checks, never for building a graph)."""
        builder = RobotDiagramBuilder(time_step=0.0)
        models.add_package(builder.parser().package_map())
        ProcessModelDirectives(
            WorkcellDirectives(scenario, include_objects=objects_welded, weld_objects=True),
            builder.plant(),
            builder.parser(),
        )
        plant = builder.plant()
        robot = plant.GetModelInstanceByName(ROBOT)
        plant.Finalize()
        self._checker = SceneGraphCollisionChecker(
            model=builder.Build(),
            robot_model_instances=[robot],
            edge_step_size=edge_step,
            env_collision_padding=0.0,
            self_collision_padding=0.0,
        )
        self.lower = plant.GetPositionLowerLimits()[:ARM_DOF]
        self.upper = plant.GetPositionUpperLimits()[:ARM_DOF]
        self._fingers = finger_positions(1.0)

    def _full(self, q: np.ndarray) -> np.ndarray:
        return np.concatenate([q, self._fingers])

    def config_free(self, q: np.ndarray) -> bool:
        return bool(self._checker.CheckConfigCollisionFree(self._full(q)))

    def configs_free(self, qs: np.ndarray) -> np.ndarray:
        full = [self._full(q) for q in qs]
        return np.array(self._checker.CheckConfigsCollisionFree(full, parallelize=True), bool)

    def clearance(self, qs: np.ndarray, instance: str, influence: float) -> float:
        """Smallest signed distance (m) between the robot at any of the configurations qs
        and model instance ``instance`` (negative where they overlap), or ``influence``
        where it stays farther."""
        plant = self._checker.plant()
        bodies = set(plant.GetBodyIndices(plant.GetModelInstanceByName(instance)))
        near = [influence]
        for q in qs:
            table = self._checker.CalcRobotClearance(self._full(q), influence)
            pairs = zip(table.other_indices(), table.distances(), strict=True)
            near += [d for other, d in pairs if other in bodies]
        return float(min(near))

    def edges_free(self, q: np.ndarray, edges: np.ndarray) -> np.ndarray:
        """Whether each edge's linear interpolation is collision free at ``edge_step``."""
        pairs = [(self._full(q[i]), self._full(q[j])) for i, j in edges]
        return np.array(self._checker.CheckEdgesCollisionFree(pairs, parallelize=True), bool)
