"""The PPS Graph (reach paper §I.C, Figs. 2–3; grasp paper §II.A).

Nodes n_i hold the proprioceptive vector q_i = Q(n_i) and the visual percepts P(n_i, c) of
every camera c, observed with no foreground objects present. Directed edges e_ij are
feasible moves by linear interpolation in joint space, each with the image region the
gripper sweeps, G(e_ij, c) (eq. 1). Plain numpy; no Drake here.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field

import networkx as nx
import numpy as np

KINDS = ("sampled", "learning")
SWEPT_METHODS = ("exact", "hull", "none")


@dataclass
class CameraPercepts:
    """One camera's view of every node and edge.

    rgb (N, H, W, 3) uint8: P(n_i, c). gripper, robot (N, H, W) bool: G(n_i, c), R(n_i, c).
    swept (E, H, W) bool: G(e_ij, c), row e for edge ``edges[e]``; None in a graph built
    with ``swept="none"`` (the grasp paper plans from node percepts alone). depth (N, H, W)
    float32 metres (0 or inf: no return), hand_centre (N, 3): c_i = (u, v, d), and finger
    (N, 3): the direction of the fingers from wrist to tips in (u, v, d) (pixels, pixels,
    m; ``perception.masks.finger_vector``), NaN where unknown, for depth cameras only
    (grasp paper §II.A, §V.B).

    moments (E, H, W) uint16, where the graph has them: the move along e_ij split into up to
    16 successive parts, bit k of a pixel set where the gripper covered it during part k;
    ``swept == (moments != 0)``. They tell whether the gripper met a region in several
    cameras at one moment, which the union G(e_ij, c) alone cannot (see
    ``learning.features.synchronous_cover``). For a sampled graph e_ij and e_ji share
    one recording, so the parts' order is that of the lower-numbered node's move.

    arm_moments (E, H, W) uint16, where the graph has them: the same parts for the rest of
    the robot, R minus G, in every frame of the move (its whole arm sweeps far more than the
    gripper; see ``learning.features.arm_contact``).
    """

    rgb: np.ndarray
    gripper: np.ndarray
    robot: np.ndarray
    swept: np.ndarray | None
    depth: np.ndarray | None = None
    hand_centre: np.ndarray | None = None
    finger: np.ndarray | None = None
    moments: np.ndarray | None = None
    arm_moments: np.ndarray | None = None


@dataclass
class GraphInfo:
    """How a graph was made: enough to make it again."""

    kind: str
    seed: int
    scenario_yaml: str
    settings: dict = field(default_factory=dict)
    versions: dict = field(default_factory=dict)
    # Edges that the k-nearest-neighbour rule proposed but the collision checker rejected.
    dropped_edges: int = 0
    # Joint vectors drawn, collision free among them, and kept by the sampling rule (and,
    # for hand-near-surface and natural-near-surface, kept where the hand is seen near a
    # surface).
    sampled: dict = field(default_factory=dict)


@dataclass
class PpsGraph:
    """Nodes q (N, 7), directed edges (E, 2) as node-index pairs, and per-camera percepts.
    ``info`` is None in the agent's own view of a graph (``sealed``)."""

    q: np.ndarray
    edges: np.ndarray
    cameras: dict[str, CameraPercepts]
    info: GraphInfo | None

    def sealed(self) -> PpsGraph:
        """What the agent may know of this graph: its nodes, edges and the percepts it made
        from its own images, without ``info`` (the scenario's text: camera poses and fields
        of view, object placements). One view per graph object, so that what an agent
        builds on it (``GraspPlanner.of``) is shared by every trial on the graph."""
        if self.info is None:
            return self
        view = self.__dict__.get("_sealed")
        if view is None:
            view = self.__dict__["_sealed"] = PpsGraph(self.q, self.edges, self.cameras, None)
        return view

    @property
    def num_nodes(self) -> int:
        return len(self.q)

    @property
    def num_edges(self) -> int:
        return len(self.edges)

    def edge_index(self, i: int, j: int) -> int:
        """Row of directed edge e_ij; KeyError when there is none."""
        return self._edge_rows()[(i, j)]

    def _edge_rows(self) -> dict[tuple[int, int], int]:
        if getattr(self, "_rows", None) is None:
            self._rows = {(int(i), int(j)): e for e, (i, j) in enumerate(self.edges)}
        return self._rows

    def out_edges(self, i: int) -> np.ndarray:
        """Rows of the edges leaving node i."""
        return np.flatnonzero(self.edges[:, 0] == i)

    def node_distance(self, i: int, j: int) -> float:
        """Euclidean distance between q_i and q_j (§I.C)."""
        return float(np.linalg.norm(self.q[i] - self.q[j]))

    def to_networkx(self) -> nx.DiGraph:
        """The topology the agent plans on: nodes 0..N-1, edges with their row ``e``."""
        graph = nx.DiGraph()
        graph.add_nodes_from(range(self.num_nodes))
        graph.add_edges_from((int(i), int(j), {"e": e}) for e, (i, j) in enumerate(self.edges))
        return graph

    def digest(self) -> str:
        """SHA-256 of the graph's data (joint vectors, edges, every percept array, kind and
        seed): equal for equal graphs, whatever file they were read from."""
        h = hashlib.sha256()
        h.update(json.dumps({"kind": self.info.kind, "seed": self.info.seed}).encode())
        for array in self._arrays():
            h.update(str(array.dtype).encode() + str(array.shape).encode())
            h.update(np.ascontiguousarray(array).tobytes())
        return h.hexdigest()

    def _arrays(self):
        yield self.q
        yield self.edges
        for name in sorted(self.cameras):
            percepts = self.cameras[name]
            yield from (percepts.rgb, percepts.gripper, percepts.robot)
            if percepts.swept is not None:
                yield percepts.swept
            if percepts.depth is not None:
                yield percepts.depth
                yield percepts.hand_centre
            if percepts.finger is not None:
                yield percepts.finger
            if percepts.moments is not None:
                yield percepts.moments
            if percepts.arm_moments is not None:
                yield percepts.arm_moments

    def out_degrees(self) -> np.ndarray:
        return np.bincount(self.edges[:, 0], minlength=self.num_nodes)

    def degree_stats(self) -> dict[str, float]:
        out_degree = self.out_degrees()
        return {
            "min": int(out_degree.min()),
            "max": int(out_degree.max()),
            "mean": float(out_degree.mean()),
        }

    def edge_lengths(self) -> np.ndarray:
        """‖q_j − q_i‖ (rad) of every directed edge e_ij: how far one interpolated move
        goes (grasp paper §II.A: edges "sufficiently small to assume interpolated motion is
        safe")."""
        i, j = self.edges.T
        return np.linalg.norm(self.q[j] - self.q[i], axis=1)

    def nearest_distances(self) -> np.ndarray:
        """Each node's joint-space distance (rad) to its nearest other node, edge or not."""
        from scipy.spatial import cKDTree

        if self.num_nodes < 2:
            return np.full(self.num_nodes, np.inf)
        distance, _ = cKDTree(self.q).query(self.q, k=2)
        return distance[:, 1]

    def components(self) -> list[np.ndarray]:
        """The connected components (each edge taken both ways, as the reach paper's edges
        are symmetric), largest first (ties: lowest node first), each its sorted nodes."""
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        n = self.num_nodes
        i, j = self.edges.T if self.num_edges else (np.zeros(0, int), np.zeros(0, int))
        adjacency = coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n))
        _, labels = connected_components(adjacency, directed=True, connection="weak")
        parts = [np.flatnonzero(labels == k) for k in np.unique(labels)]
        return sorted(parts, key=lambda nodes: (-len(nodes), int(nodes[0])))

    def nearest_connected_node(self, q: np.ndarray) -> int:
        """The node of the largest component nearest ``q`` in joint space: a start from
        which a plan can reach most of the graph (the node nearest ``q`` may have no edges
        at all in a sampled graph)."""
        largest = self.components()[0]
        return int(largest[np.argmin(np.linalg.norm(self.q[largest] - q, axis=1))])

    def neighbours(self, i: int) -> np.ndarray:
        """N(n_i): the nodes one edge away from n_i (grasp paper §V.A)."""
        return self.edges[self.out_edges(i), 1]
