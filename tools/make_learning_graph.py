"""Writes pps_drake/graph/learning_graph.yaml: the Learning Graph's poses (reach paper §II.B).

The experimenter's part: inverse kinematics puts the fingertips on a 3 x 3 grid 43 cm
(across) by 30 cm (away from the robot) at 2 cm above the table, gripper pointing down,
and the 40 directed edges join grid neighbours, diagonals included (20 pairs, both ways).
Every pose and every edge's interpolation is checked collision free. Run from the
repository root: ``python tools/make_learning_graph.py``.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

from pps_drake.workcell.collision import FeasibilityChecker
from pps_drake.workcell.experimenter import gripper_down_at, robot_plant
from pps_drake.workcell.scenario import LoadScenario

OUT = Path(__file__).resolve().parents[1] / "pps_drake" / "graph" / "learning_graph.yaml"
X_ROWS = (0.50, 0.65, 0.80)  # m, away from the robot
Y_COLUMNS = (0.55, 0.335, 0.12)  # m, from the robot's left towards its middle
TIP_ABOVE_TABLE = 0.02  # m; at 1.5 cm the n5-n8 interpolation dips into the table


def main() -> None:
    scenario = LoadScenario("reach")
    plant = robot_plant(scenario)
    z = scenario.table_top_height + TIP_ABOVE_TABLE
    guess = np.array(scenario.initial_arm_position)
    grid = {}
    for r, x in enumerate(X_ROWS):
        for c, y in enumerate(Y_COLUMNS):
            # Fingers open roughly along world y (within 35 degrees, where the arm can).
            grid[(r, c)] = guess = gripper_down_at(plant, [x, y, z], guess, fingers_along=[0, 1, 0])
    names = {cell: f"n{1 + 3 * cell[0] + cell[1]}" for cell in grid}
    pairs = [
        (a, b)
        for a, b in itertools.combinations(sorted(grid), 2)
        if max(abs(a[0] - b[0]), abs(a[1] - b[1])) == 1
    ]
    edges = [(a, b) for a, b in pairs] + [(b, a) for a, b in pairs]
    checker = FeasibilityChecker(scenario)
    q = np.array([grid[cell] for cell in sorted(grid)])
    assert checker.configs_free(q).all()
    index = {cell: i for i, cell in enumerate(sorted(grid))}
    free = checker.edges_free(q, np.array([(index[a], index[b]) for a, b in edges]))
    assert free.all(), [
        (names[a], names[b]) for (a, b), ok in zip(edges, free, strict=True) if not ok
    ]
    lines = [
        "# The Learning Graph (reach paper §II.B): 9 poses with the fingertips on a 3 x 3 grid",
        f"# {100 * (Y_COLUMNS[0] - Y_COLUMNS[-1]):.0f} cm x "
        f"{100 * (X_ROWS[-1] - X_ROWS[0]):.0f} cm, "
        f"{100 * TIP_ABOVE_TABLE:.1f} cm above the table, and 40 directed edges between grid",
        "# neighbours (diagonals included). Joint angles in radians: s0, s1, e0, e1, w0, w1, w2.",
        "# Written by tools/make_learning_graph.py.",
        "nodes:",
    ]
    for cell in sorted(grid):
        lines.append(f"  {names[cell]}: [{', '.join(f'{v:.4f}' for v in grid[cell])}]")
    lines.append("edges:")
    for a, b in sorted(edges, key=lambda e: (index[e[0]], index[e[1]])):
        lines.append(f"  - [{names[a]}, {names[b]}]")
    OUT.write_text("\n".join(lines) + "\n")
    print(f"wrote {OUT} with {len(grid)} nodes and {len(edges)} edges")


if __name__ == "__main__":
    main()
