"""A figure like the reach paper's Fig. 2: the graph's nodes at the 3D end-effector
positions, with three 2D projections. For people only: the agent sees none of this."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402

from pps_drake.graph.pps_graph import PpsGraph  # noqa: E402
from pps_drake.workcell.experimenter import fingertip_positions, robot_plant  # noqa: E402
from pps_drake.workcell.scenario import LoadScenarioText  # noqa: E402


def plot_graph(graph: PpsGraph, path: str | Path) -> Path:
    """Writes the figure as PNG; returns its path. A graph of RGB-D percepts gets the grasp
    paper's Fig. 1(b) instead (``plot_node_centres``)."""
    depth = [c for c, p in graph.cameras.items() if p.hand_centre is not None]
    if depth:
        return plot_node_centres(graph, depth[0], path)
    scenario = LoadScenarioText(graph.info.scenario_yaml, source="graph file scenario")
    p = fingertip_positions(robot_plant(scenario), graph.q)
    undirected = np.unique(np.sort(graph.edges, axis=1), axis=0)
    title = (
        f"{graph.info.kind} PPS Graph: {graph.num_nodes} nodes, {graph.num_edges} directed edges"
    )
    if _flat(p):
        return _plot_flat(p, undirected, title, path)
    fig = plt.figure(figsize=(12, 9))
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
        _projection(ax2, p, undirected, a, b)
        ax2.set_title(name)
    return _save(fig, path)


FLAT = 0.1  # a graph whose heights span less than this share of its width is drawn from above


def _flat(p: np.ndarray) -> bool:
    """Whether the nodes' fingertips lie nearly in one horizontal plane (the Learning
    Graph's, 2 cm above the table), where side views and a 3D view show only a line."""
    return bool(np.ptp(p[:, 2]) < FLAT * max(np.ptp(p[:, 0]), np.ptp(p[:, 1]), 1e-9))


def _projection(ax, p: np.ndarray, undirected: np.ndarray, a: int, b: int) -> None:
    ax.add_collection(LineCollection(p[undirected][:, :, [a, b]], colors="0.75", linewidths=0.4))
    ax.scatter(p[:, a], p[:, b], s=6, color="tab:red")
    ax.set_xlabel("xyz"[a] + " (m)")
    ax.set_ylabel("xyz"[b] + " (m)")
    ax.set_aspect("equal", adjustable="datalim")


def _plot_flat(p: np.ndarray, undirected: np.ndarray, title: str, path: str | Path) -> Path:
    """A flat graph from above alone, its heights in the title, a small one's nodes numbered."""
    fig, ax = plt.subplots(figsize=(7, 6))
    _projection(ax, p, undirected, 0, 1)
    if len(p) <= 30:
        for n, (x, y, _) in enumerate(p):
            ax.annotate(str(n), (x, y), xytext=(4, 4), textcoords="offset points", fontsize=8)
    low, high = p[:, 2].min(), p[:, 2].max()
    ax.set_title(
        f"{title}\nfingertips from above (all at z {low:.3f}-{high:.3f} m: side views omitted)"
    )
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
    from pps_drake.planning.jacobian import jacobian_nodes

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
