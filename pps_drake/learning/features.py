"""Features of an edge and an object, computable before the move (reach paper eqs. 9–10).

O = O_k(n(k), c), the object's silhouette where it was last seen; G = G(e_ij, c), the
region the gripper sweeps along the edge.
"""

from __future__ import annotations

from collections.abc import Mapping

import cv2
import numpy as np

from pps_drake.perception.masks import iou

D_FEATURES = 7  # per camera (eq. 10)
SYNCHRONOUS = "synchronous"  # the feature of synchronous contact, beside the cameras in B
SYNCHRONOUS_COVER = "synchronous_cover"  # ... covering at least COVER of the object
COVER = 0.25  # fraction of the object's silhouette, in every camera at one moment
ARM_CONTACT = "arm_contact"  # the rest of the arm meets the object at one moment


def features_without(moments: bool, arm: bool) -> frozenset[str]:
    """The features a graph cannot give its edges: synchronous contact and cover without
    the gripper's moments, the arm's contact without the arm's."""
    dropped = frozenset() if moments else frozenset({SYNCHRONOUS, SYNCHRONOUS_COVER})
    return dropped if arm else dropped | {ARM_CONTACT}


def intersection_features(
    swept: Mapping[str, np.ndarray], objects: Mapping[str, np.ndarray]
) -> frozenset[str]:
    """B, the set of cameras c with B_c ≡ [G(e_ij, c) ∩ O_k(n(k), c) ≠ ∅] (eq. 9)."""
    return frozenset(c for c in objects if c in swept and np.any(swept[c] & objects[c]))


def synchronous_cover(
    moments: Mapping[str, np.ndarray], objects: Mapping[str, np.ndarray]
) -> float:
    """How much of the object the gripper covers at one moment of the move, in every camera
    of ``moments`` that sees it: max over parts k of min over those cameras c of the
    fraction of O_k(n(k), c) with bit k set in ``moments[c]`` (CameraPercepts.moments).
    A refinement of B (eq. 9): G(e_ij, c) is the union over the whole move, so a long move
    can meet the object in each camera at a different moment, passing above or behind it;
    then the cover is 0. Also 0 when no camera sees the object."""
    cover = None
    for c, obj in objects.items():
        if c not in moments or not obj.any():
            continue
        codes = moments[c][obj]
        bits = (codes[:, None] >> np.arange(8 * codes.itemsize, dtype=codes.dtype)) & 1
        fraction = bits.mean(axis=0)
        cover = fraction if cover is None else np.minimum(cover, fraction)
    return 0.0 if cover is None else float(cover.max())


def arm_contact(arm_moments: Mapping[str, np.ndarray], objects: Mapping[str, np.ndarray]) -> bool:
    """Whether the rest of the arm (CameraPercepts.arm_moments) meets the object at one
    moment of the move in every camera that sees it, two cameras at least: the arm's
    counterpart of synchronous contact. G(e_ij, c) is the gripper's region only (eq. 1), so
    a move that strikes an object with the forearm has B = {} for it."""
    met = None
    seen = 0
    for c, obj in objects.items():
        if c not in arm_moments or not obj.any():
            continue
        seen += 1
        parts = np.bitwise_or.reduce(arm_moments[c][obj])
        met = parts if met is None else met & parts
    return seen >= 2 and bool(met)


def edge_features(
    swept: Mapping[str, np.ndarray],
    moments: Mapping[str, np.ndarray] | None,
    objects: Mapping[str, np.ndarray],
    arm_moments: Mapping[str, np.ndarray] | None = None,
) -> frozenset[str]:
    """B (eq. 9), refined where the graph has moments and B holds two cameras or more: with
    SYNCHRONOUS when the gripper meets the object in all of them at one moment
    (``synchronous_cover`` > 0), and SYNCHRONOUS_COVER too when at that moment it covers at
    least COVER of the object in each; with ARM_CONTACT where the graph has the arm's
    moments and ``arm_contact`` holds. P(Bump | B) is learned over these sets as over the
    paper's, so experience decides how much each counts."""
    b = intersection_features(swept, objects)
    if arm_moments is not None and arm_contact(arm_moments, objects):
        b = b | {ARM_CONTACT}
    cameras = [c for c in b if c in swept]
    if len(cameras) < 2 or moments is None:
        return b
    cover = synchronous_cover({c: moments[c] for c in cameras}, objects)
    if cover >= COVER:
        return b | {SYNCHRONOUS, SYNCHRONOUS_COVER}
    return b | {SYNCHRONOUS} if cover > 0 else b


def _erode(mask: np.ndarray, size: int) -> np.ndarray:
    if size <= 1:
        return mask
    kernel = np.ones((size, size), np.uint8)
    eroded = cv2.erode(mask.astype(np.uint8), kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0)
    return eroded.astype(bool)


def _smallest_separating_square(a: np.ndarray, b: np.ndarray, erode_a: bool, erode_b: bool) -> int:
    """argmin_s [erode(a, square(s)) ∩ erode(b, square(s)) = ∅], eroding only the chosen
    masks; s = 1 leaves a mask as it is (eq. 10, D_5–D_7)."""
    size = 1
    while True:
        ea = _erode(a, size) if erode_a else a
        eb = _erode(b, size) if erode_b else b
        if not np.any(ea & eb):
            return size
        size += 1


NO_OVERLAP = np.array([0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0])  # D_1..D_7 of disjoint masks


def d_features(obj: np.ndarray, swept: np.ndarray) -> np.ndarray:
    """D_1..D_7 for one camera (eq. 10): |O∩G|, |O∩G|/|O|, |O∩G|/|G|, IOU(O, G), and the
    smallest erosion squares that separate O from G eroding O, G, or both."""
    both = np.count_nonzero(obj & swept)
    if both == 0:  # disjoint: no overlap, and the masks as they are (s = 1) are apart
        return NO_OVERLAP.copy()
    n_obj, n_swept = np.count_nonzero(obj), np.count_nonzero(swept)
    return np.array(
        [
            both,
            both / n_obj if n_obj else 0.0,
            both / n_swept if n_swept else 0.0,
            iou(obj, swept) or 0.0,
            _smallest_separating_square(obj, swept, True, False),
            _smallest_separating_square(obj, swept, False, True),
            _smallest_separating_square(obj, swept, True, True),
        ],
        dtype=float,
    )


def d_vector(
    swept: Mapping[str, np.ndarray], objects: Mapping[str, np.ndarray], cameras: list[str]
) -> np.ndarray:
    """D, the 7 features of every camera in ``cameras`` order (21 for three cameras). A
    camera that does not see the object contributes D = 0 but D_5..D_7 = 1 (no overlap)."""
    parts = []
    for c in cameras:
        obj = objects.get(c)
        if obj is None:
            obj = np.zeros_like(swept[c])
        parts.append(d_features(obj, swept[c]))
    return np.concatenate(parts)
