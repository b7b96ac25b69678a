"""The local Jacobian of the grasp paper (§V.C–D, eq. 4): a hand point's image-space change
per joint change, fitted at a PPS Graph node from its edges, and the configuration that
brings the point to a target.

Plain numpy over the nodes' configurations q (N,7) and one hand point's stored image per
node (N,3), (u, v, d) scaled as ``planning.grasp.scaled`` makes them. Beyond the paper:
``LocalModels`` predicts the point off the graph from the nodes nearest a configuration,
and ``servo_step`` closes eq. 4 on the hand as seen.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping

import numpy as np

Neighbours = Callable[[int], Iterable[int]] | Mapping[int, Iterable[int]]

MIN_NEIGHBOURS = 7
"""Fewest neighbours with valid depth for Ĵ(n_i) to be defined (§V.C: m ≥ 7)."""

REFINE_NODES = 5
"""Nodes of N_J whose local models ``LocalModels.predict`` blends."""
REFINE_WIDTH = 0.2
"""rad: how fast a node's weight in ``LocalModels.predict`` falls off with its distance."""


def neighbour_fn(neighbours: Neighbours) -> Callable[[int], Iterable[int]]:
    """``neighbours`` as a function; a node missing from a Mapping has no neighbours."""
    if isinstance(neighbours, Mapping):
        return lambda n: neighbours.get(n, ())
    return neighbours


# --- §V.C–D: local Jacobian and the inverse-Jacobian target (eq. 4) -----------------------


def local_jacobian(dQ: np.ndarray, dC: np.ndarray) -> np.ndarray:
    """Least-squares Ĵ (7×3) of ΔQ Ĵ = ΔC (§V.C), ΔQ (m,7) joint changes and ΔC (m,3)
    image-space changes over the m edges at a node. Raises ValueError when m < 7, a row is
    non-finite or ΔQ is rank-deficient."""
    dQ, dC = np.asarray(dQ, dtype=np.float64), np.asarray(dC, dtype=np.float64)
    m = dQ.shape[0]
    if dQ.ndim != 2 or dC.shape != (m, 3):
        raise ValueError(f"ΔQ {dQ.shape} and ΔC {dC.shape} must be (m,7) and (m,3)")
    if m < MIN_NEIGHBOURS:
        raise ValueError(f"m = {m} neighbours, need at least {MIN_NEIGHBOURS}")
    if not (np.all(np.isfinite(dC)) and np.all(np.isfinite(dQ))):
        raise ValueError(f"non-finite rows among the m = {m} rows of ΔQ, ΔC")
    rank = np.linalg.matrix_rank(dQ)
    if rank < dQ.shape[1]:
        raise ValueError(f"ΔQ of m = {m} rows has rank {rank} < {dQ.shape[1]}")
    return np.linalg.lstsq(dQ, dC, rcond=None)[0]


def _deltas(q, centres, i: int, neighbours: Iterable[int]) -> tuple[np.ndarray, np.ndarray]:
    """ΔQ, ΔC from node i to its neighbours with finite centres."""
    if not np.all(np.isfinite(centres[i])):
        raise ValueError(f"node {i} has no valid centre")
    js = [j for j in sorted({int(j) for j in neighbours} - {i}) if np.all(np.isfinite(centres[j]))]
    js = np.asarray(js, dtype=np.int64)
    return q[js] - q[i], centres[js] - centres[i]


def node_jacobian(
    q: np.ndarray, centres: np.ndarray, i: int, neighbours: Iterable[int]
) -> np.ndarray:
    """Ĵ(n_i) from ΔQ = q_j − q_i, ΔC = c_j − c_i over the neighbours j with finite centres
    (§V.C); q (N,7), centres (N,3). Raises ValueError as ``local_jacobian`` does, or when
    c_i is not finite."""
    q, centres = np.asarray(q, dtype=np.float64), np.asarray(centres, dtype=np.float64)
    return local_jacobian(*_deltas(q, centres, i, neighbours))


def jacobian_nodes(
    q: np.ndarray, centres: np.ndarray, neighbours: Neighbours, n: int
) -> np.ndarray:
    """N_J (§V.C): sorted indices of the nodes i < n with finite c_i and at least 7
    neighbours with finite centres whose ΔQ has full rank."""
    q, centres = np.asarray(q, dtype=np.float64), np.asarray(centres, dtype=np.float64)
    nbrs = neighbour_fn(neighbours)
    out = []
    for i in range(n):
        if not np.all(np.isfinite(centres[i])):
            continue
        dQ, _ = _deltas(q, centres, i, nbrs(i))
        if len(dQ) >= MIN_NEIGHBOURS and np.linalg.matrix_rank(dQ) == q.shape[1]:
            out.append(i)
    return np.asarray(out, dtype=np.int64)


def held_out_error(q: np.ndarray, centres: np.ndarray, i: int, neighbours: Iterable[int]) -> float:
    """How well Ĵ(n_i) predicts a move it was not fitted on: ‖ĉ_h − c_h‖ / ‖c_h − c_i‖ for
    node i's nearest neighbour h with a finite centre, held out, ĉ_h = c_i + (q_h − q_i) Ĵ
    from the other neighbours (§V.C). NaN where node i has no finite centre, fewer than
    ``MIN_NEIGHBOURS`` + 1 neighbours with finite centres, or a rank-deficient rest."""
    if not np.all(np.isfinite(centres[i])):
        return math.nan
    dQ, dC = _deltas(q, centres, int(i), neighbours)
    if len(dQ) < MIN_NEIGHBOURS + 1:
        return math.nan
    order = np.argsort(np.linalg.norm(dQ, axis=1))
    held, rest = order[0], order[1:]
    try:
        J = local_jacobian(dQ[rest], dC[rest])
    except ValueError:  # the rest's ΔQ is rank-deficient
        return math.nan
    still = np.linalg.norm(dC[held])
    return float(np.linalg.norm(dQ[held] @ J - dC[held]) / still) if still > 0 else math.nan


def jacobian_error_ratio(
    q: np.ndarray, centres: np.ndarray, nodes: Iterable[int], neighbours: Neighbours
) -> float:
    """How local Ĵ is: the median over ``nodes`` of ``held_out_error``. Near 0, eq. 4
    refines; near 1, predicting the move is no better than predicting no motion. NaN where
    no node has it defined."""
    q, centres = np.asarray(q, dtype=np.float64), np.asarray(centres, dtype=np.float64)
    nbrs = neighbour_fn(neighbours)
    ratios = [held_out_error(q, centres, int(i), nbrs(int(i))) for i in nodes]
    ratios = [r for r in ratios if math.isfinite(r)]
    return float(np.median(ratios)) if ratios else math.nan


def jacobian_target(
    q_p: np.ndarray,
    v_pt: np.ndarray,
    J: np.ndarray,
    lower: np.ndarray | None = None,
    upper: np.ndarray | None = None,
) -> np.ndarray:
    """Eq. 4: q_p + v_pt Ĵ(n_p)⁺, Ĵ⁺ = pinv(Ĵ) (3×7) — the minimum-norm Δq with Δq Ĵ = v_pt
    — clipped to [lower, upper] when given."""
    q = np.asarray(q_p, dtype=np.float64) + np.asarray(v_pt, dtype=np.float64) @ np.linalg.pinv(J)
    if lower is not None or upper is not None:
        q = np.clip(q, lower, upper)
    return q


# --- ours, beyond the paper: the local models off the graph -------------------------------


class LocalModels:
    """One hand point's local models over a graph: Ĵ(n) at each node n of N_J (``nodes``),
    fitted on first use from its ``neighbours`` (§V.C), and from them the point's image at
    any configuration. §V.C: "this method provides an estimate at any configuration, as the
    estimate for the nearest configuration in a node is sufficient"; ``predict`` blends the
    REFINE_NODES nearest."""

    def __init__(
        self,
        q: np.ndarray,
        points: np.ndarray,
        nodes: np.ndarray,
        neighbours: Neighbours,
        lower: np.ndarray | None = None,
        upper: np.ndarray | None = None,
    ):
        """``lower`` and ``upper`` bound the configurations ``refine`` gives."""
        self.q = np.asarray(q, dtype=np.float64)
        self.lower, self.upper = lower, upper
        self.points = np.asarray(points, dtype=np.float64)
        self.nodes = np.asarray(nodes, dtype=np.int64)
        if not len(self.nodes):
            raise ValueError("no node has a local model (N_J is empty)")
        self._neighbours = neighbour_fn(neighbours)
        self._jacobians: dict[int, np.ndarray] = {}

    def jacobian(self, n: int) -> np.ndarray:
        """Ĵ(n) (7×3), n a node of N_J."""
        n = int(n)
        if n not in self._jacobians:
            self._jacobians[n] = node_jacobian(self.q, self.points, n, self._neighbours(n))
        return self._jacobians[n]

    def nearest(self, x: np.ndarray, count: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """The ``count`` nodes of N_J nearest configuration x in joint space, nearest first,
        and their distances (rad)."""
        gaps = np.linalg.norm(self.q[self.nodes] - np.asarray(x, dtype=np.float64), axis=1)
        order = np.argsort(gaps, kind="stable")[:count]
        return self.nodes[order], gaps[order]

    def predict(
        self, x: np.ndarray, count: int = REFINE_NODES, width: float = REFINE_WIDTH
    ) -> tuple[np.ndarray, np.ndarray]:
        """The point's image at configuration x and its Jacobian there: ĉ(x) = Σ w_j (c_j +
        (x − q_j) Ĵ(n_j)) and Ĵ(x) = Σ w_j Ĵ(n_j) over the ``count`` nodes n_j of N_J
        nearest x, w_j ∝ exp(−½ (‖x − q_j‖ / width)²), summing to 1."""
        x = np.asarray(x, dtype=np.float64)
        near, gaps = self.nearest(x, count)
        w = np.exp(-0.5 * (gaps**2 - gaps[0] ** 2) / width**2)  # the nearest weighs 1 first
        w /= w.sum()
        Js = np.stack([self.jacobian(n) for n in near])  # (count, 7, 3)
        c = self.points[near] + np.einsum("mi,mij->mj", x - self.q[near], Js)
        return w @ c, np.einsum("m,mij->ij", w, Js)

    def refine(self, x: np.ndarray, c_t: np.ndarray) -> np.ndarray:
        """One Newton step towards ĉ(x) = c_t: x + (c_t − ĉ(x)) Ĵ(x)⁺ (``predict``), clipped
        to [lower, upper]. From eq. 4's configuration, it corrects eq. 4's extrapolation
        from n_p by the models of the nodes nearest where that put the hand."""
        c, J = self.predict(x)
        out = np.asarray(x, dtype=np.float64) + (
            np.asarray(c_t, dtype=np.float64) - c
        ) @ np.linalg.pinv(J)
        if self.lower is not None or self.upper is not None:
            out = np.clip(out, self.lower, self.upper)
        return out


# --- ours, beyond the paper: eq. 4 closed on the hand as seen ------------------------------


def servo_step(
    q: np.ndarray,
    seen: np.ndarray,
    c_t: np.ndarray,
    J: np.ndarray,
    gain: float,
    cap: float,
    lower: np.ndarray | None = None,
    upper: np.ndarray | None = None,
    reach: float | None = None,
    posture: np.ndarray | None = None,
) -> np.ndarray:
    """One step of eq. 4 from the hand as seen: q + gain · (c_t − seen) Ĵ⁺, the step's norm
    capped at ``cap`` rad, clipped to [lower, upper]; with ``reach``, c_t − seen first
    shortened to at most that length; with ``posture``, the step also takes gain · (posture
    − q) within the null space of Ĵ, which leaves the hand's point where the first part
    puts it (``null_space``). Repeated after each move, it corrects the local linear
    model's error instead of trusting it over the whole final move."""
    c_t, seen = np.asarray(c_t, dtype=np.float64), np.asarray(seen, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    error = float(np.linalg.norm(c_t - seen))
    if reach is not None and error > reach:
        c_t = seen + (c_t - seen) * reach / error
    dq = gain * (c_t - seen)
    dq = dq @ np.linalg.pinv(J)
    if posture is not None:
        dq = dq + null_space(J, gain * (np.asarray(posture, dtype=np.float64) - q))
    norm = float(np.linalg.norm(dq))
    if norm > cap:
        dq *= cap / norm
    out = q + dq
    if lower is not None or upper is not None:
        out = np.clip(out, lower, upper)
    return out


def null_space(J: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """The part of the joint change dq (7,) that Ĵ (7×3, full column rank) maps to no change
    of the hand's point: dq − (dq Ĵ) Ĵ⁺."""
    dq = np.asarray(dq, dtype=np.float64)
    return dq - (dq @ J) @ np.linalg.pinv(J)
