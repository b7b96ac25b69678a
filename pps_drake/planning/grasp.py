"""Planning grasps on the PPS Graph (grasp paper §II.A, §IV, §V.B, eqs. 1–3).

Plain numpy: the reach criteria and eq. 1 over stored depth images, the alignment score of a
final edge (eqs. 2–3), and the hand's and the target's points that a final move joins. The
local Jacobian (§V.C) and eq. 4 are ``planning.jacobian``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from pps_drake.planning.jacobian import Neighbours, neighbour_fn

Interval = tuple[float, float]


# --- §IV: candidate final nodes and eq. 1 -------------------------------------------------


def intervals_overlap(a: Interval | None, b: Interval | None) -> bool:
    """Whether closed intervals a and b intersect (the second §IV criterion); False if
    either is None."""
    if a is None or b is None:
        return False
    return max(a[0], b[0]) <= min(a[1], b[1])


def depth_interval_iou(a: Interval | None, b: Interval | None) -> float:
    """|a ∩ b| / |a ∪ b| of closed depth intervals (eq. 1). 0.0 when either is None or they
    are disjoint; 1.0 when they meet but the union has zero length (the same point)."""
    if not intervals_overlap(a, b):
        return 0.0
    assert a is not None and b is not None
    union = max(a[1], b[1]) - min(a[0], b[0])
    if union <= 0:
        return 1.0
    return (min(a[1], b[1]) - max(a[0], b[0])) / union


def _masked_range(values: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-row [min, max] of ``values`` where ``mask`` (both (n,h,w)); ±inf where empty."""
    lo = np.where(mask, values, np.inf).min(axis=(1, 2))
    hi = np.where(mask, values, -np.inf).max(axis=(1, 2))
    return lo.astype(np.float64), hi.astype(np.float64)


def reach_candidates(
    gripper: np.ndarray,
    node_depth: np.ndarray,
    target: np.ndarray,
    depth_now: np.ndarray,
    chunk: int = 512,
) -> tuple[np.ndarray, np.ndarray]:
    """Candidate final nodes by the §IV criteria, and their eq.-1 scores.

    ``gripper`` (N,H,W) bool g_i, ``node_depth`` (N,H,W) depth p_i in metres, ``target``
    (H,W) bool t, ``depth_now`` (H,W) depth I_0; a depth that is non-finite or ≤ 0 is no
    return. Node i is a candidate when g_i ∩ t ≠ ∅ and D(p_i, g_i ∩ t) ∩ D(I_0, g_i ∩ t) ≠ ∅,
    D(I, M) being [min, max] of I's valid depths in M (no valid depth in either fails).

    Everything is cropped to the bounding box of t and vectorised over nodes, ``chunk``
    nodes at a time to bound memory. Returns (ascending int64 node indices, float64 scores).
    """
    gripper = np.asarray(gripper, dtype=bool)
    target = np.asarray(target, dtype=bool)
    none = np.zeros(0, np.int64), np.zeros(0, np.float64)
    rows, cols = np.flatnonzero(target.any(axis=1)), np.flatnonzero(target.any(axis=0))
    if rows.size == 0 or gripper.shape[0] == 0:
        return none
    box = np.s_[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
    t = target[box]
    i0 = np.asarray(depth_now)[box]
    ok0 = t & np.isfinite(i0) & (i0 > 0)
    g = gripper[(slice(None), *box)] & t
    depth = np.asarray(node_depth)[(slice(None), *box)]
    hits = np.flatnonzero(g.any(axis=(1, 2)))
    found, scores = [], []
    for start in range(0, hits.size, chunk):
        idx = hits[start : start + chunk]
        m, p = g[idx], depth[idx]
        with np.errstate(invalid="ignore"):
            p_lo, p_hi = _masked_range(p, m & np.isfinite(p) & (p > 0))
        i_lo, i_hi = _masked_range(np.broadcast_to(i0, m.shape), m & ok0)
        lo, hi = np.maximum(p_lo, i_lo), np.minimum(p_hi, i_hi)
        ok = np.isfinite(p_lo) & np.isfinite(i_lo) & (lo <= hi)
        union = np.maximum(p_hi, i_hi)[ok] - np.minimum(p_lo, i_lo)[ok]
        inter = (hi - lo)[ok]
        with np.errstate(divide="ignore", invalid="ignore"):
            scores.append(np.where(union > 0, inter / union, 1.0))
        found.append(idx[ok])
    if not found:
        return none
    return np.concatenate(found).astype(np.int64), np.concatenate(scores).astype(np.float64)


def final_node(candidates: np.ndarray, scores: np.ndarray) -> int | None:
    """n_f = argmax of eq. 1 over the candidates (ties: lowest node index); None if none."""
    candidates, scores = np.asarray(candidates), np.asarray(scores, dtype=np.float64)
    if candidates.size == 0:
        return None
    best = scores == scores.max()
    return int(candidates[best].min())


# --- §V.B: alignment of the final edge (eqs. 2–3) -----------------------------------------


def cosine_similarity(a: np.ndarray, b: np.ndarray) -> float:
    """a·b / (|a||b|); nan if either has zero norm."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    if na == 0 or nb == 0:
        return math.nan
    return float(a @ b) / (na * nb)


def _eq2(v_p, v_f, c_p, c_f, c_t) -> dict[str, np.ndarray]:
    """The vectors of eq. 2 as float arrays."""
    v_p, v_f, c_p, c_f, c_t = (np.asarray(x, dtype=np.float64) for x in (v_p, v_f, c_p, c_f, c_t))
    return {"p": v_p, "f": v_f, "pf": c_f - c_p, "pt": c_t - c_p, "ft": c_t - c_f}


_INFORMATIVE = ("p-f", "p-pf", "p-pt", "f-pf", "f-pt", "pf-pt")
_UNINFORMATIVE = ("ft-p", "ft-f", "ft-pf", "ft-pt")


def pairwise_cosines(
    v_p: np.ndarray, v_f: np.ndarray, c_p: np.ndarray, c_f: np.ndarray, c_t: np.ndarray
) -> dict[str, float]:
    """Cosine similarity of every pair of eq.-2 vectors, keyed "p-f", …, "pf-pt" for the six
    informative pairs and "ft-p", "ft-f", "ft-pf", "ft-pt" for v_ft = c_t − c_f (§V.B)."""
    v = _eq2(v_p, v_f, c_p, c_f, c_t)
    return {
        k: cosine_similarity(*(v[s] for s in k.split("-"))) for k in _INFORMATIVE + _UNINFORMATIVE
    }


def alignment(
    v_p: np.ndarray, v_f: np.ndarray, c_p: np.ndarray, c_f: np.ndarray, c_t: np.ndarray
) -> float:
    """Eq. 3: min cosine similarity over the six pairs of {v_p, v_f, v_pf, v_pt} (eq. 2),
    with v_pf = c_f − c_p and v_pt = c_t − c_p, all in commensurable (u, v, d) units (see
    ``depth_scale``). −inf when any of the four vectors is zero or non-finite."""
    v = _eq2(v_p, v_f, c_p, c_f, c_t)
    four = [v[s] for s in ("p", "f", "pf", "pt")]
    if any(not np.all(np.isfinite(x)) or not np.any(x) for x in four):
        return -math.inf
    return min(cosine_similarity(*(v[s] for s in k.split("-"))) for k in _INFORMATIVE)


def aligned_edges(
    candidates: np.ndarray,
    neighbours: Neighbours,
    centres: np.ndarray,
    fingers: np.ndarray,
    c_t: np.ndarray,
    exclude: Iterable[tuple[int, int]] = (),
) -> list[tuple[int, int, float]]:
    """Every final edge e(n_p, n_f) with its eq.-3 value, best first (§V.B, Fig. 2b): n_f
    any candidate final node, n_p any neighbour of n_f that is not itself a candidate.
    ``centres`` c_i and ``fingers`` v_i are (N,3), already scaled; pairs touching a NaN row
    are skipped, and so are the pairs (n_p, n_f) in ``exclude`` (edges already tried). Ties
    keep ascending n_f, then n_p."""
    nbrs = neighbour_fn(neighbours)
    cand = {int(c) for c in np.asarray(candidates).ravel()}
    tried = {(int(p), int(f)) for p, f in exclude}
    edges = []
    for f in sorted(cand):
        for p in sorted({int(j) for j in nbrs(f)} - cand):
            if (p, f) in tried:
                continue
            value = alignment(fingers[p], fingers[f], centres[p], centres[f], c_t)
            if math.isfinite(value):
                edges.append((p, f, value))
    return sorted(edges, key=lambda e: -e[2])  # stable: ties keep their order


def best_aligned_edge(
    candidates: np.ndarray,
    neighbours: Neighbours,
    centres: np.ndarray,
    fingers: np.ndarray,
    c_t: np.ndarray,
    exclude: Iterable[tuple[int, int]] = (),
) -> tuple[int, int, float] | None:
    """The final edge maximising eq. 3 (``aligned_edges``' first), as (n_p, n_f, value);
    None if no pair is usable."""
    edges = aligned_edges(candidates, neighbours, centres, fingers, c_t, exclude)
    return edges[0] if edges else None


def depth_scale(centres: np.ndarray) -> float:
    """Pixels per metre k making (u, v, d) commensurable for eq. 3: mean(std u, std v) / std d
    over the finite rows of the (N,3) node centres c_i.

    This uses only the agent's own graph (the spread of its hand centres in image and depth),
    no camera intrinsics: a metre of depth counts as much as the typical image-plane spread
    over the typical depth spread. Raises ValueError when the depth spread is zero or
    undefined.
    """
    c = np.asarray(centres, dtype=np.float64)
    c = c[np.all(np.isfinite(c), axis=1)]
    sd = c.std(axis=0) if len(c) >= 2 else np.zeros(3)
    if not sd[2] > 0:
        raise ValueError(f"depth spread of {len(c)} finite node centres is zero or undefined")
    return float((sd[0] + sd[1]) / 2 / sd[2])


def scaled(c: np.ndarray, k: float) -> np.ndarray:
    """A copy of c ((3,) or (N,3), (u, v, d)) with d multiplied by k (see ``depth_scale``)."""
    out = np.array(c, dtype=np.float64)
    out[..., 2] *= k
    return out


def halfway_down(
    top: np.ndarray, down: np.ndarray, surface: np.ndarray, k: float, reach: float = 60.0
) -> np.ndarray | None:
    """The point (u, v, d) half way from ``top`` (u, v, d) along ``down`` (scaled (u, v, d))
    to the surface 1/d = a u + b v + c (``surface`` = (a, b, c)): where the middle of an
    object standing on the surface lies for fingers coming down along ``down``. None when
    the line meets the surface farther than ``reach`` scaled pixels, or not at all."""
    down = np.asarray(down, dtype=np.float64)
    steps = np.arange(0.0, reach, 0.05)[:, None] * (down / np.linalg.norm(down))
    points = scaled(top, k) + steps
    beneath = k / (np.column_stack([points[:, :2], np.ones(len(points))]) @ surface)
    through = np.flatnonzero(points[:, 2] >= beneath)
    if not len(through):
        return None
    point = scaled(top, k) + steps[through[0]] / 2
    point[2] /= k
    return point


# --- ours, beyond the paper: the hand's points a final move brings to the target -------


def tip_points(centres: np.ndarray, fingers: np.ndarray) -> np.ndarray:
    """The fingertip half's centre c_i + v_i / 2 of each hand ((N,3) or (3,), (u, v, d)): the
    point between the fingers that a grasp must bring to the target, where the whole
    gripper's centre c_i lies behind it, towards the wrist (``finger_vector`` splits the
    gripper at c_i into a wrist half and a tip half, v_i joining their centres)."""
    return np.asarray(centres, dtype=np.float64) + 0.5 * np.asarray(fingers, dtype=np.float64)


def finger_ends(centres: np.ndarray, fingers: np.ndarray) -> np.ndarray:
    """The fingers' ends c_i + v_i of each hand ((N,3) or (3,), (u, v, d)): half a finger
    vector beyond the fingertip half's centre (``tip_points``), where the gripper segment
    ends and the break beam crosses between the pads. Eq. 4 brings this point onto the
    target's centre (``agent.grasp_planner.GraspPlanner``)."""
    return np.asarray(centres, dtype=np.float64) + np.asarray(fingers, dtype=np.float64)


# --- ours: features of an approach, for a model learned from the agent's own grasps --------

APPROACH_FEATURES = (
    *("p-f", "p-pf", "p-pt", "f-pf", "f-pt", "pf-pt"),  # eq. 3's six cosines (§V.B)
    *("finger u", "finger v", "finger d"),  # v_p's direction in (u, v, d)
    "gap f-t",  # ‖c_t − c_f‖, scaled (u, v, d): how far n_f's hand lies from the target
    "jacobian error",  # Ĵ(n_p)'s held-out error (``held_out_error``); 1 where undefined
)


def approach_features(
    v_p: np.ndarray,
    v_f: np.ndarray,
    c_p: np.ndarray,
    c_f: np.ndarray,
    c_t: np.ndarray,
    jacobian_error: float,
) -> np.ndarray:
    """The APPROACH_FEATURES of a final edge towards c_t, all perceived at planning time
    (scaled (u, v, d)); a cosine that is undefined counts as 0, an undefined Jacobian error
    as 1 (no better than predicting no motion)."""
    cosines = pairwise_cosines(v_p, v_f, c_p, c_f, c_t)
    six = [cosines[k] for k in _INFORMATIVE]
    v_p = np.asarray(v_p, dtype=np.float64)
    norm = float(np.linalg.norm(v_p))
    direction = v_p / norm if norm > 0 and np.all(np.isfinite(v_p)) else np.zeros(3)
    gap = float(np.linalg.norm(np.asarray(c_t, float) - np.asarray(c_f, float)))
    error = jacobian_error if math.isfinite(jacobian_error) else 1.0
    x = np.array([*six, *direction, gap, error], dtype=np.float64)
    return np.where(np.isfinite(x), x, 0.0)
