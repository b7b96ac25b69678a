"""The agent's side of the grasp paper: what it sees of a target in its RGB-D image and the
trajectory it chooses for a reach or a grasp (grasp paper §IV–V, eqs. 1–4, Figs. 1–2).

Plain numpy over the graph's node percepts (g_i, p_i, c_i, v_i) and the current image; the
planning arithmetic itself is ``planning.grasp``. Nothing here knows a camera pose, an
object pose or the arm's geometry.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import networkx as nx
import numpy as np

from pps_drake.agent.looks import ServoLook, TargetView, WristLook
from pps_drake.agent.methods import BY_NAME, METHODS
from pps_drake.graph.pps_graph import PpsGraph
from pps_drake.learning.approach import ApproachModel
from pps_drake.perception.masks import (
    gripper_segment,
    hand_centre,
    near,
    opening_vector,
    seen_finger_vector,
    surface_fit,
    top_centre,
    valid_depth,
    without_depth_edges,
)
from pps_drake.planning.grasp import (
    aligned_edges,
    alignment,
    approach_features,
    depth_scale,
    final_node,
    finger_ends,
    halfway_down,
    pairwise_cosines,
    reach_candidates,
    scaled,
    tip_points,
)
from pps_drake.planning.jacobian import (
    LocalModels,
    held_out_error,
    jacobian_nodes,
    jacobian_target,
    servo_step,
)
from pps_drake.planning.wrist import (
    cross_angle,
    off_square,
    surface_normal,
    target_axis,
    wrist_joint,
)

# The planner's part of the closed-loop final move (``ServoLook``; the loop is ``agent.servo``).
SERVO_GAIN = 0.8  # share of the eq.-4 step taken before looking again
SERVO_CAP = 0.3  # rad: the largest step
CLEAR_PX = 6  # pixels around the target that a clear path's stored arm keeps out of
APPROACH_TOP = 10  # the best final edges by eq. 3 among which a trusted approach model chooses
SQUARE_TOP = 10  # the best final edges by eq. 3 among which ``smooth`` chooses the squarest
WRIST_JACOBIANS = 300  # nodes of N_J whose local models find the wrist joint


@dataclass
class GraspPlan:
    """A trajectory: graph nodes from the start to n_p, then the final move to n_f or, for the
    local-Jacobian method, to the configuration ``q_final`` off the graph (eq. 4)."""

    method: str
    path: list[int]  # start ... n_p (the penultimate node)
    n_f: int | None
    q_final: np.ndarray | None
    candidates: int
    info: dict = field(default_factory=dict)

    @property
    def n_p(self) -> int:
        return self.path[-1]


class GraspPlanner:
    """Plans on one camera's node percepts of a grasp graph, edge cost ‖q_i − q_j‖ with all
    joints weighted equally (§IV, Fig. 1e)."""

    def __init__(self, graph: PpsGraph, camera: str):
        percepts = graph.cameras[camera]
        if percepts.depth is None or percepts.finger is None:
            raise ValueError(f"camera {camera!r} of this graph has no depth percepts")
        self.graph = graph
        self.percepts = percepts
        self.topology = nx.DiGraph()
        self.topology.add_nodes_from(range(graph.num_nodes))
        self.topology.add_weighted_edges_from(
            (int(i), int(j), graph.node_distance(int(i), int(j))) for i, j in graph.edges
        )
        self._neighbours = [graph.neighbours(i) for i in range(graph.num_nodes)]
        centres = percepts.hand_centre
        self.k = depth_scale(centres)  # pixels per metre that make (u, v, d) commensurable
        self.centres = scaled(centres, self.k)
        self.fingers = scaled(percepts.finger, self.k)
        self.n_j = jacobian_nodes(graph.q, centres, self.neighbours, graph.num_nodes)
        # The fingertip halves' centres, which the closed-loop final move brings to c_t.
        self.tips = scaled(tip_points(centres, percepts.finger), self.k)
        self._jacobian_errors: dict[int, float] = {}
        # The joint range the agent has experienced: its sampled nodes' extremes.
        self.lower, self.upper = graph.q.min(axis=0), graph.q.max(axis=0)

    @classmethod
    def of(cls, graph: PpsGraph, camera: str) -> GraspPlanner:
        """The graph's planner for ``camera``, made once per graph object: every trial's
        agent plans on the same graph, and a planner holds a copy of its depth images."""
        planners = graph.__dict__.setdefault("_grasp_planners", {})
        if camera not in planners:
            planners[camera] = cls(graph, camera)
        return planners[camera]

    def neighbours(self, i: int) -> np.ndarray:
        return self._neighbours[i]

    def candidates(self, target: TargetView) -> tuple[np.ndarray, np.ndarray]:
        """Candidate final nodes and their eq.-1 scores."""
        return reach_candidates(
            self.percepts.gripper, self.percepts.depth, target.mask, target.depth
        )

    def plan(
        self,
        start: int,
        target: TargetView,
        method: str,
        exclude: frozenset = frozenset(),
        approach: ApproachModel | None = None,
    ) -> GraspPlan | None:
        """The trajectory of ``method`` from ``start``, the final edges ``exclude`` (pairs
        (n_p, n_f)) left out of eq. 3's choice; a trusted ``approach`` model chooses among
        eq. 3's APPROACH_TOP best (``closed-loop``). None when no candidate is reachable."""
        if method not in METHODS:
            raise ValueError(f"unknown grasp method {method!r}: expected one of {METHODS}")
        lengths, paths = nx.single_source_dijkstra(self.topology, start, weight="weight")
        nodes, scores = self.candidates(target)
        reachable = np.array([n in lengths for n in nodes], bool)
        nodes, scores = nodes[reachable], scores[reachable]
        n_f = final_node(nodes, scores)
        if n_f is None:
            return None
        base = {"eq1_best": float(scores.max()), "candidates": [int(n) for n in nodes]}
        if method == "baseline" or not np.all(np.isfinite(target.centre)):
            path = paths[n_f]
            if len(path) < 2:
                path = [start, start]
            plan = GraspPlan("baseline", path[:-1], n_f, None, len(nodes), base)
            return self._describe(plan, target)
        c_t = scaled(target.centre, self.k)
        graph_paths = lengths, paths
        if BY_NAME[method].clear_path:
            clear = self.clear_paths(start, target, nodes)
            base["clear_path"] = clear is not None
            if clear is not None:
                lengths, paths = clear

        def reachable_neighbours(n: int) -> np.ndarray:
            return np.array([m for m in self._neighbours[n] if m in lengths], int)

        edges = aligned_edges(nodes, reachable_neighbours, self.centres, self.fingers, c_t, exclude)
        if not edges and base.get("clear_path"):  # no clear way to any n_p: the graph's own
            base["clear_path"] = False
            lengths, paths = graph_paths
            edges = aligned_edges(
                nodes, reachable_neighbours, self.centres, self.fingers, c_t, exclude
            )
        if not edges:
            return None
        n_p, n_f, value = edges[0]
        if approach is not None and approach.trusted and BY_NAME[method].closed:
            top = edges[:APPROACH_TOP]
            scores = approach.log_ratio(np.array([self.approach(p, f, c_t) for p, f, _ in top]))
            k = int(np.argmax(scores))
            n_p, n_f, value = top[k]
            base = base | {"approach": {"rank_by_eq3": k, "log_ratio": float(scores[k])}}
        if BY_NAME[method].smooth:
            squarest = self._squarest(edges[:SQUARE_TOP], target)
            if squarest is not None:
                k, off = squarest
                n_p, n_f, value = edges[k]
                base = base | {"square": {"rank_by_eq3": k, "off_square": off}}
        plan = GraspPlan(method, paths[n_p], n_f, None, len(nodes), base | {"eq3": value})
        # Eq. 4's move, planned here; a servo's steps are PpsAgent's, at every look.
        if BY_NAME[method].final_move == "jacobian" and len(self.n_j_tips):
            aim = self.aim(target, n_p, method)
            plan.q_final, plan.info["jacobian_node"] = self._jacobian_final(n_p, aim)
            if BY_NAME[method].refine:  # corrected by the models nearest where eq. 4 leads
                plan.info["q_eq4"] = plan.q_final.tolist()
                plan.q_final = self.end_models.refine(plan.q_final, scaled(aim, self.k))
        return self._describe(plan, target)

    def _squarest(self, edges: list, target: TargetView) -> tuple[int, float] | None:
        """Of ``edges`` (n_p, n_f, eq. 3), the index of the one whose n_p's stored image
        shows the opening nearest square to the target's main axis, both seen in the plane
        of the surface beneath it (§V.A's third condition, read off the graph), and how far
        from square (rad); None when the surface, the axis or every opening is unseen."""
        normal = self.surface_normal(target)
        axis = None if normal is None else self.target_axis(target, normal)
        offs = []
        for n in [int(e[0]) for e in edges] if axis is not None else []:
            finger, opening = self.percepts.finger[n], None
            if np.all(np.isfinite(finger)):
                depth = without_depth_edges(self.percepts.depth[n])
                opening = opening_vector(self.percepts.gripper[n], depth, finger)
            angle = None if opening is None else cross_angle(scaled(opening, self.k), normal)
            offs.append(np.inf if angle is None else off_square(angle, axis[0]))
        k = int(np.argmin(offs)) if offs else 0
        return (k, float(offs[k])) if offs and np.isfinite(offs[k]) else None

    def clear_paths(
        self, start: int, target: TargetView, candidates: np.ndarray
    ) -> tuple[dict, dict] | None:
        """Least-cost paths from ``start`` that keep the hand and arm off the target (ours)
        until their last node: through no candidate final node (its stored gripper meets
        the target, §IV) and no node whose stored image of the rest of the arm meets the
        target's mask, dilated by CLEAR_PX, at overlapping depths (the same test, asked of
        the arm); ``start`` excepted. A path through such a node sweeps the block from its
        place before the final move begins. A left-out node other than a candidate may
        still end a path, one edge from a clear node: n_p lies beside the target. (lengths,
        paths) as ``networkx.single_source_dijkstra`` gives them; None when no node is left
        out."""
        around = near(target.mask, CLEAR_PX)
        arm, _ = reach_candidates(self.percepts.robot, self.percepts.depth, around, target.depth)
        final = set(np.asarray(candidates).tolist())
        blocked = (set(arm.tolist()) | final) - {start}
        if not blocked:
            return None
        free = self.topology.subgraph(n for n in self.topology if n not in blocked)
        lengths, paths = nx.single_source_dijkstra(free, start, weight="weight")
        clear = dict(lengths)  # a left-out node ends a path; it never leads on to another
        for b in sorted(blocked - final):
            ways = [
                (clear[m] + self.graph.node_distance(m, b), int(m))
                for m in self._neighbours[b]
                if m in clear
            ]
            if ways:
                length, m = min(ways)
                lengths[b], paths[b] = length, [*paths[m], b]
        return lengths, paths

    def _jacobian_final(self, n_p: int, c_t: np.ndarray) -> tuple[np.ndarray, int]:
        """q_p + v_pt Ĵ(n_p)⁺ (eq. 4), the hand's point the fingers' ends, c + v (``ends``):
        where the break beam lies between them, which the move brings onto the target's
        centre c_t, so that the fingers stand on either side of it. (The paper's hand point,
        "the center of mass of the grippers" of its Fig. 1, lies behind the fingers' ends:
        brought onto c_t, as the whole gripper's centroid or the fingertip halves' centre,
        it drives the fingers past the target into the table.) Ĵ, the ends' local
        Jacobian, at n_p or, where n_p ∉ N_J, at the nearest node of N_J in joint space
        (§V.D)."""
        q, models = self.graph.q, self.end_models
        node = n_p if n_p in set(models.nodes.tolist()) else int(models.nearest(q[n_p])[0][0])
        v_pt = scaled(c_t, self.k) - self.ends[n_p]
        return jacobian_target(q[n_p], v_pt, models.jacobian(node), self.lower, self.upper), node

    @cached_property
    def ends(self) -> np.ndarray:
        """The fingers' ends c_i + v_i of every node, between which the break beam lies: eq.
        4's point (scaled (u, v, d), ``planning.grasp.finger_ends``)."""
        return scaled(finger_ends(self.percepts.hand_centre, self.percepts.finger), self.k)

    @cached_property
    def end_models(self) -> LocalModels:
        """The fingers' ends' local models over N_J (``planning.jacobian.LocalModels``),
        clipped to the joint range the agent has experienced."""
        nbrs = self._neighbours.__getitem__
        return LocalModels(self.graph.q, self.ends, self.n_j_tips, nbrs, self.lower, self.upper)

    @cached_property
    def tip_models(self) -> LocalModels:
        """The fingertip halves' centres' local models over N_J (``tips``)."""
        return LocalModels(self.graph.q, self.tips, self.n_j_tips, self._neighbours.__getitem__)

    def approach(self, n_p: int, n_f: int, c_t: np.ndarray) -> np.ndarray:
        """The APPROACH_FEATURES of the final edge e(n_p, n_f) towards c_t (scaled)."""
        if n_p not in self._jacobian_errors:
            q, nbrs = self.graph.q, self._neighbours[n_p]
            self._jacobian_errors[n_p] = held_out_error(q, self.tips, n_p, nbrs)
        args = (self.fingers[n_p], self.fingers[n_f], self.centres[n_p], self.centres[n_f])
        return approach_features(*args, c_t, self._jacobian_errors[n_p])

    def trial_approach(self, record: dict) -> np.ndarray | None:
        """The APPROACH_FEATURES of the final edge a grasp trial's record planned, towards
        the target as it first saw it; None when it planned none or saw no centre."""
        plan = record.get("plan")
        centre = np.asarray(record.get("target_centre") or [np.nan] * 3, float)
        if not plan or plan.get("n_f") is None or not np.all(np.isfinite(centre)):
            return None
        return self.approach(int(plan["path"][-1]), int(plan["n_f"]), scaled(centre, self.k))

    @cached_property
    def n_j_tips(self) -> np.ndarray:
        """N_J for the fingertip halves' centres (``tips``)."""
        return jacobian_nodes(self.graph.q, self.tips, self.neighbours, self.graph.num_nodes)

    @cached_property
    def wrist(self) -> int:
        """The wrist joint (``planning.wrist.wrist_joint``), from the tip centres' local
        models at up to WRIST_JACOBIANS nodes of N_J spread evenly over it."""
        nodes = self.n_j_tips
        if not len(nodes):
            raise ValueError("no node of the graph has a local model to find the wrist in")
        spread = np.linspace(0, len(nodes) - 1, min(WRIST_JACOBIANS, len(nodes)))
        return wrist_joint([self.tip_models.jacobian(i) for i in nodes[spread.astype(int)]])

    def surface_normal(self, target: TargetView) -> np.ndarray | None:
        """The unit normal (scaled (u, v, d), towards the camera) at the target's centre of
        the surface it stands on (``perception.masks.surface_fit``,
        ``planning.wrist.surface_normal``); None if unseen."""
        coef = surface_fit(target.mask, target.depth)
        if coef is None or not np.all(np.isfinite(target.centre)):
            return None
        return surface_normal(coef, target.centre[:2], self.k)

    def wrist_look(
        self, q: np.ndarray, rgb: np.ndarray, depth: np.ndarray, normal: np.ndarray | None = None
    ) -> WristLook | None:
        """Where the line between the fingers lies (``WristLook``): in the plane across
        them, or across ``normal`` (scaled (u, v, d)) where given; None when the hand or a
        side of its fingers is unseen."""
        node, gripper, depth, finger = self.seen_hand(q, rgb, depth)
        if finger is None:
            return None
        opening = opening_vector(gripper, depth, finger)
        if opening is None:
            return None
        finger, opening = scaled(finger, self.k), scaled(opening, self.k)
        if normal is not None:
            finger = np.asarray(normal, float)
        weight = float(np.linalg.norm(opening))
        return WristLook(cross_angle(opening, finger), weight, finger)

    def seen_hand(self, q: np.ndarray, rgb: np.ndarray, depth: np.ndarray, turned: bool = False):
        """The node of N_J (tips) nearest q (nearest in every joint but the wrist when the
        wrist is ``turned`` off the graph's range of it), the gripper segment, the depth read
        off silhouette edges, and the seen finger vector, its sense that node's (None if
        unseen)."""
        if turned:
            keep = np.arange(len(q)) != self.wrist
            nodes = self.n_j_tips
            gaps = np.linalg.norm((self.graph.q[nodes] - q)[:, keep], axis=1)
            node = int(nodes[np.argmin(gaps)])
        else:
            node = int(self.tip_models.nearest(q)[0][0])
        gripper = gripper_segment(rgb)
        depth = without_depth_edges(depth)
        return node, gripper, depth, seen_finger_vector(gripper, depth, self.percepts.finger[node])

    def target_axis(self, target: TargetView, finger: np.ndarray) -> tuple[float, float] | None:
        """The target's main axis across ``finger`` (``planning.wrist.target_axis``), from its
        mask's pixels with valid depth."""
        mask = target.mask & valid_depth(target.depth)
        vs, us = np.nonzero(mask)
        points = scaled(np.column_stack([us, vs, target.depth[vs, us]]), self.k)
        return target_axis(points, finger)

    def aim(self, target: TargetView, n_p: int, method: str) -> np.ndarray:
        """The point (u, v, d) of the target that ``method``'s final move brings the hand's
        point to from n_p (``GraspMethod.aim``): c_t, or the grasp point where it is seen."""
        point = self.grasp_point(target, n_p) if BY_NAME[method].aim == "top" else None
        return target.centre if point is None else point

    def grasp_point(self, target: TargetView, n_p: int) -> np.ndarray | None:
        """Where the target's middle lies for fingers coming down along v_p (n_p's), in
        (u, v, d): the centre of its top (``perception.masks.top_centre``), lowered along v_p
        half way to the surface it stands on (``perception.masks.surface_fit``). The centre
        c_t of its visible pixels leans towards the camera, for its near faces show: by 1.3
        cm (median) from the red block's upright axis, where the open fingers leave 0.65 cm
        either side of it; its top's centre lies 0.4 cm from that axis (docs/grasp.md). None
        when the surface or the top is not seen."""
        coef = surface_fit(target.mask, target.depth)
        finger = self.fingers[n_p]
        if coef is None or not np.all(np.isfinite(finger)):
            return None
        top = top_centre(target.mask, target.depth, coef)
        if top is None:
            return None
        return halfway_down(top, finger, coef, self.k)

    def servo_goals(
        self, n_p: int, c_t: np.ndarray, standoffs: tuple[float, ...]
    ) -> list[np.ndarray]:
        """Where the closed-loop final move brings the hand's tip half, in turn (scaled
        (u, v, d)): each of ``standoffs`` finger vectors v_p short of c_t, then c_t itself, so
        that the hand comes in along its fingers as eq. 3 asks of the final edge (§V.B)."""
        goal = scaled(c_t, self.k)
        if not np.all(np.isfinite(self.fingers[n_p])):
            return [goal]
        return [goal - back * self.fingers[n_p] for back in standoffs if back] + [goal]

    def servo(
        self,
        q: np.ndarray,
        rgb: np.ndarray,
        depth: np.ndarray,
        goal: np.ndarray,
        frozen: int | None = None,
        turned: bool = False,
        reach: float | None = None,
        posture: np.ndarray | None = None,
    ) -> ServoLook | None:
        """A look of the closed-loop final move (ours, beyond §V.D): where the hand's tip
        half is seen (scaled (u, v, d)), how far from ``goal``, and the next configuration
        (``servo_step``, aiming ``reach`` at most). Ĵ is the tip centres' at the node of N_J
        nearest q (in every joint but the wrist, once it is ``turned``), or with a
        ``posture`` to draw the arm towards, their models blended at q
        (``LocalModels.predict``); the hand's sense is the nearest node's stored finger
        vector; ``frozen`` does not move. None: the hand unseen."""
        if not len(self.n_j_tips) or not np.all(np.isfinite(goal)):
            return None
        node, gripper, depth, finger = self.seen_hand(q, rgb, depth, turned)
        centre = hand_centre(gripper, depth)
        if centre is None or finger is None:
            return None
        seen = scaled(tip_points(np.array(centre), finger), self.k)
        J = self.tip_models.jacobian(node) if posture is None else self.tip_models.predict(q)[1]
        if frozen is not None:
            J = J.copy()
            J[frozen] = 0.0  # a joint with no effect takes no share of the step
        bounds = self.lower, self.upper
        q_next = servo_step(q, seen, goal, J, SERVO_GAIN, SERVO_CAP, *bounds, reach, posture)
        return ServoLook(seen, float(np.linalg.norm(goal - seen)), q_next)

    def _describe(self, plan: GraspPlan, target: TargetView) -> GraspPlan:
        """The final edge's vectors and pairwise cosines (§V.B), for the record."""
        n_p = plan.n_p
        if plan.n_f is not None and np.all(np.isfinite(target.centre)):
            c_t = scaled(target.centre, self.k)
            args = (self.fingers[n_p], self.fingers[plan.n_f], self.centres[n_p])
            args = (*args, self.centres[plan.n_f], c_t)
            plan.info["cosines"] = pairwise_cosines(*args)
            plan.info["alignment"] = alignment(*args)
        plan.info["depth_scale_px_per_m"] = self.k
        return plan
