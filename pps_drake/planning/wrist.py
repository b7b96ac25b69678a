"""The wrist, the grasp paper's third condition (§V.A, §VII), which the paper names and
leaves unlearned; ours, beyond the paper (the ``wrist`` method).

Angles live in the plane across the fingers: the plane of scaled (u, v, d) space
(``planning.grasp.scaled``) perpendicular to the hand's finger vector v, with its first axis
the image's u direction as seen in that plane. With the fingers pointing down this is the
camera's view of the table plane. Lines have no sense, so angles are taken modulo π and
averaged as doubled angles (a unit complex number e^{2iθ} per line).

- ``cross_angle``: the angle of a vector, the line between the fingers, in that plane.
- ``target_axis``: the main axis of the target's visible points in that plane.
- ``fit_wrist_sweep``: from looks at several turns δ of the wrist joint, the model
  θ(δ) = sense · δ + phase of the opening's angle (the wrist turns the hand about its
  fingers, one radian of the plane per radian of the joint).
- ``wrist_joint``: the joint the agent turns, the one of its local Jacobians' rows that
  moves the hand's image position least (a roll about the fingers hardly moves them).
- ``preferred_offset``: the opening's angle to the target's axis at which it grasped most.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _wrap(angle: float | np.ndarray) -> float | np.ndarray:
    """Angle of a line, in [0, π)."""
    return np.mod(angle, np.pi)


def cross_basis(finger: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit axes (e1, e2) of the plane across the unit ``finger`` direction (scaled
    (u, v, d)): e1 the image's u axis less its part along the fingers, e2 = v × e1. Raises
    ValueError when the fingers point along u or are not finite."""
    f = np.asarray(finger, dtype=np.float64)
    norm = float(np.linalg.norm(f))
    if not np.isfinite(norm) or norm == 0:
        raise ValueError(f"finger vector {f} has no direction")
    f = f / norm
    e1 = np.array([1.0, 0.0, 0.0]) - f[0] * f
    if np.linalg.norm(e1) < 1e-6:
        raise ValueError(f"finger vector {f} points along the image's u axis")
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(f, e1)


def off_square(angle: float, axis: float) -> float:
    """How far (rad, in [0, π/2]) the line at ``angle`` lies from square to the line at
    ``axis`` (both in one plane): 0 when the opening crosses the target's main axis at a
    right angle (§V.A's third condition)."""
    gap = float(_wrap(angle - axis - np.pi / 2))
    return min(gap, np.pi - gap)


def cross_angle(vector: np.ndarray, finger: np.ndarray) -> float:
    """The angle in [0, π) of the line along ``vector`` in the plane across ``finger``."""
    e1, e2 = cross_basis(finger)
    v = np.asarray(vector, dtype=np.float64)
    return float(_wrap(np.arctan2(v @ e2, v @ e1)))


def surface_normal(surface: np.ndarray, at: np.ndarray, k: float) -> np.ndarray:
    """The unit normal, in scaled (u, v, d) and towards the camera, at image point ``at``
    (u, v) of the surface 1/d = a u + b v + c (``surface`` = (a, b, c)): the plane in which
    ``wrist`` and ``closed-loop`` read the opening's angle and the target's axis. Its
    depth's gradient is ∂d/∂(u, v) = -(a, b) d², so the normal lies along (k a d², k b d², 1)."""
    a, b, c = np.asarray(surface, dtype=np.float64)
    d = 1.0 / (a * at[0] + b * at[1] + c)
    normal = np.array([k * a * d**2, k * b * d**2, 1.0])
    normal /= np.linalg.norm(normal)
    return normal if normal[2] < 0 else -normal


def target_axis(points: np.ndarray, finger: np.ndarray) -> tuple[float, float] | None:
    """The main axis of the target's (N, 3) visible points (scaled (u, v, d)) in the plane
    across ``finger``: its angle in [0, π) and its elongation (the ratio of the larger to the
    smaller variance, 1 for a round target). None for fewer than 3 finite points."""
    p = np.asarray(points, dtype=np.float64)
    p = p[np.all(np.isfinite(p), axis=1)]
    if len(p) < 3:
        return None
    e1, e2 = cross_basis(finger)
    flat = (p - p.mean(axis=0)) @ np.column_stack([e1, e2])
    variances, axes = np.linalg.eigh(np.cov(flat.T))
    major = axes[:, 1]
    elongation = float(variances[1] / variances[0]) if variances[0] > 0 else float("inf")
    return float(_wrap(np.arctan2(major[1], major[0]))), elongation


@dataclass(frozen=True)
class WristModel:
    """θ(δ) = sense · δ + phase (mod π): the opening's angle across the fingers after the
    wrist joint turns by δ from where the sweep began. ``strength`` in [0, 1] is how well the
    looks agree with it (the weighted mean resultant length of the doubled residuals)."""

    phase: float
    sense: int
    strength: float

    def angle(self, turn: float) -> float:
        return float(_wrap(self.sense * turn + self.phase))

    def turn_for(self, angle: float) -> float:
        """The turn δ in [0, π) that brings the opening to ``angle``."""
        return float(_wrap(self.sense * (angle - self.phase)))


def fit_wrist_sweep(turns, angles, weights) -> WristModel:
    """The sense (±1) and phase of θ(δ) that best fit looks at wrist turns δ_k where the
    opening was seen at angle θ_k with weight w_k (the seen opening's length: short where
    the fingers overlap in the image), by circular regression of doubled angles: for each
    sense s, R_s = Σ w_k e^{2i(θ_k − s δ_k)}; the sense of the larger |R_s| and
    phase = arg(R_s) / 2. Raises ValueError with fewer than 3 looks of positive weight."""
    turns, angles, weights = (np.asarray(a, dtype=np.float64) for a in (turns, angles, weights))
    good = np.isfinite(turns) & np.isfinite(angles) & np.isfinite(weights) & (weights > 0)
    if good.sum() < 3:
        raise ValueError(f"{int(good.sum())} usable looks of the wrist sweep, need 3")
    turns, angles, weights = turns[good], angles[good], weights[good]
    fits = []
    for sense in (1, -1):
        resultant = np.sum(weights * np.exp(2j * (angles - sense * turns)))
        fits.append((abs(resultant), sense, resultant))
    length, sense, resultant = max(fits, key=lambda f: f[0])
    phase = float(_wrap(np.angle(resultant) / 2))
    return WristModel(phase, sense, float(length / weights.sum()))


OFFSET_BANDWIDTH = np.radians(15.0)  # the smoothing of the grasp rate over offsets


def preferred_offset(
    offsets, grasped, placements=None, bandwidth: float = OFFSET_BANDWIDTH
) -> tuple[float, float, int]:
    """The opening's offset to the target's axis (in [0, π)) where the trials grasped most
    often, as Experiment 1 adopts the opening that repeated most grasps: the maximum over a
    1° grid of the kernel-smoothed grasp rate (Σ_grasps w K + r) / (Σ_trials u K + 1), K =
    exp(κ (cos 2(Δ − Δ_i) − 1)) with κ = 1 / (2 · bandwidth)² (a von Mises kernel on the
    doubled angle), and one pseudo-trial at the overall grasp rate r, so that where few
    trials were made the rate falls back to r instead of to that of the nearest few.

    Each placement counts once: a trial's grasp weighs w = 1 / (its placement's grasps) and
    the trial u = 1 / (its placement's trials), so that a placement that grasps at every
    offset says nothing of the offset, and one that grasps at one says much
    (``placements``: one label per trial; none, every trial its own placement).
    Returns the offset, its smoothed rate and the number of grasps; trials without an
    offset are left out. Raises ValueError when no trial grasped."""
    offsets = np.asarray(offsets, dtype=np.float64)
    grasped = np.asarray(grasped, dtype=bool)
    labels = np.arange(len(offsets)) if placements is None else np.asarray(placements)
    tried = np.isfinite(offsets)
    offsets, grasped, labels = offsets[tried], grasped[tried], labels[tried]
    n = int(grasped.sum())
    if n == 0:
        raise ValueError("no grasp to learn the wrist from")
    _, place, trials = np.unique(labels, return_inverse=True, return_counts=True)
    grasps = np.bincount(place, weights=grasped, minlength=len(trials))
    w = np.where(grasped, 1.0 / np.maximum(grasps[place], 1.0), 0.0)
    u = 1.0 / trials[place]
    grid = np.radians(np.arange(180.0))
    kappa = 1.0 / (2.0 * bandwidth) ** 2
    kernel = np.exp(kappa * (np.cos(2.0 * (grid[:, None] - offsets[None, :])) - 1.0))
    overall = w.sum() / u.sum()
    rate = ((kernel * w).sum(axis=1) + overall) / ((kernel * u).sum(axis=1) + 1.0)
    best = int(np.argmax(rate))
    return float(grid[best]), float(rate[best]), n


def wrist_joint(jacobians: list[np.ndarray]) -> int:
    """The joint whose row of the local Jacobians Ĵ (7×3, §V.C) is smallest in median norm:
    the one that turns the hand about its fingers, barely moving where it is seen. Raises
    ValueError for no Jacobian."""
    if not jacobians:
        raise ValueError("no local Jacobian to find the wrist in")
    norms = np.array([np.linalg.norm(J, axis=1) for J in jacobians])
    return int(np.argmin(np.median(norms, axis=0)))


def wrist_target(value: float, near: float, lower: float, upper: float) -> float:
    """The joint value value + nπ nearest ``near`` within [lower, upper] (the opening is a
    line: it repeats every π turn); the nearer limit when none lies within."""
    candidates = value + np.pi * np.arange(-4, 5)
    inside = candidates[(candidates >= lower) & (candidates <= upper)]
    if len(inside) == 0:
        return float(np.clip(value, lower, upper))
    return float(inside[np.argmin(np.abs(inside - near))])
