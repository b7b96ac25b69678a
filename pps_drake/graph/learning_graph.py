"""The Learning Graph (reach paper §II.B, Fig. 3): 9 nodes that put the gripper in a
near-planar region slightly above the table, joined by 40 directed edges.

The poses are data, as an experimenter records the poses they guided the arm to:
``learning_graph.yaml`` beside this file (written by ``tools/make_learning_graph.py``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from pps_drake.workcell.scenario import ARM_DOF

LEARNING_GRAPH = Path(__file__).with_name("learning_graph.yaml")


def load(path: Path = LEARNING_GRAPH) -> tuple[np.ndarray, np.ndarray]:
    """(q (9, 7), directed edges (40, 2)) with 0-based node indices; n_1 is node 0."""
    data = yaml.safe_load(path.read_text())
    names = list(data["nodes"])
    q = np.array([data["nodes"][name] for name in names], dtype=float)
    if q.ndim != 2 or q.shape[1] != ARM_DOF:
        raise ValueError(f"{path}: key 'nodes' must map names to {ARM_DOF} joint angles")
    index = {name: i for i, name in enumerate(names)}
    try:
        edges = np.array([(index[a], index[b]) for a, b in data["edges"]], dtype=np.int64)
    except KeyError as e:
        raise ValueError(f"{path}: key 'edges' names unknown node {e}") from None
    return q, edges
