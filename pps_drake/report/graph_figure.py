"""A figure like the reach paper's Fig. 2: the graph's nodes at the 3D end-effector
positions, with three 2D projections. For people only: the agent sees none of this."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402

from pps_drake.experimenter import fingertip_positions, robot_plant  # noqa: E402
from pps_drake.graph.pps_graph import PpsGraph  # noqa: E402
from pps_drake.scenario import LoadScenarioText  # noqa: E402


def plot_graph(graph: PpsGraph, path: str | Path) -> Path:
    """Writes the figure as PNG; returns its path. A graph of RGB-D percepts gets the grasp
    paper's Fig. 1(b) instead (``plot_node_centres``)."""
    depth = [c for c, p in graph.cameras.items() if p.hand_centre is not None]
    if depth:
        return plot_node_centres(graph, depth[0], path)
    scenario = LoadScenarioText(graph.info.scenario_yaml, source="graph file scenario")
    p = fingertip_positions(robot_plant(scenario), graph.q)
    undirected = np.unique(np.sort(graph.edges, axis=1), axis=0)
    fig = plt.figure(figsize=(12, 9))
    title = (
        f"{graph.info.kind} PPS Graph: {graph.num_nodes} nodes, {graph.num_edges} directed edges"
    )
    fig.suptitle(title)
    ax = fig.add_subplot(2, 2, 1, projection="3d")
    for i, j in undirected:
        ax.plot(*p[[i, j]].T, color="0.7", linewidth=0.4)
    ax.scatter(*p.T, s=6, color="tab:red")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title("(a) end-effector positions")
    for k, (a, b, name) in enumerate(
        [(0, 1, "(b) top: x-y"), (0, 2, "(c) side: x-z"), (1, 2, "(d) front: y-z")]
    ):
        ax2 = fig.add_subplot(2, 2, k + 2)
        ax2.add_collection(
            LineCollection(p[undirected][:, :, [a, b]], colors="0.75", linewidths=0.4)
        )
        ax2.scatter(p[:, a], p[:, b], s=6, color="tab:red")
        ax2.set_xlabel("xyz"[a] + " (m)")
        ax2.set_ylabel("xyz"[b] + " (m)")
        ax2.set_aspect("equal", adjustable="datalim")
        ax2.set_title(name)
    return _save(fig, path)


def _save(fig, path: str | Path) -> Path:
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_node_centres(graph: PpsGraph, camera: str, path: str | Path) -> Path:
    """The grasp paper's Fig. 1(b): every node's hand centre (u_i, v_i) over the camera's
    image of the empty table (the per-pixel median of the nodes' images, in which the arm,
    always somewhere else, does not show), nodes of N_J in red, the others grey."""
    from pps_drake.perception.masks import background_image
    from pps_drake.planning.grasp import jacobian_nodes

    percepts = graph.cameras[camera]
    centres = percepts.hand_centre
    in_j = np.zeros(graph.num_nodes, bool)
    in_j[jacobian_nodes(graph.q, centres, graph.neighbours, graph.num_nodes)] = True
    fig, ax = plt.subplots(figsize=(8, 6.4))
    ax.imshow(background_image(percepts.rgb))
    ax.scatter(*centres[~in_j, :2].T, s=5, color="0.6", label=f"not in N_J ({(~in_j).sum()})")
    ax.scatter(*centres[in_j, :2].T, s=5, color="tab:red", label=f"N_J ({in_j.sum()})")
    ax.set_title(f"{graph.num_nodes} nodes: hand centres as {camera} sees them (Fig. 1b)")
    ax.legend(fontsize=8, loc="lower left")
    ax.axis("off")
    return _save(fig, path)
