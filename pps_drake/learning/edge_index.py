"""B and D (reach paper eqs. 9–10) of every edge of a graph for one object at once: the
planning step's hot path, equal to ``learning.features``' per-edge definitions.

An object silhouette is small and a swept region G(e_ij, c) large, so everything is read at
the object's pixels: |O ∩ G| of every edge is one gather of G at O's pixels, B_c is that
count > 0, and D_1–D_4 follow from the counts. D_5–D_7 (the smallest erosion squares that
separate O from G) come from each mask's *erosion depth* f(p), the largest square whose
erosion keeps pixel p (``erosion_depth``): eroding O, G or both by a square of side s leaves
them meeting iff some pixel has f_O(p) ≥ s and G(p), G's f_G(p) ≥ s and O(p), or both, so
the smallest separating side is one more than the largest such f. f_G is needed only at O's
pixels and is computed on a window of G around O, widened where the window's edge could
have cut it short.
"""

from __future__ import annotations

from collections.abc import Mapping

import cv2
import numpy as np

from pps_drake.learning.features import (
    ARM_CONTACT,
    COVER,
    D_FEATURES,
    NO_OVERLAP,
    SYNCHRONOUS,
    SYNCHRONOUS_COVER,
)

MARGIN = 14  # px around an object's bounding box in which G's erosion depth is read
RECENT = 16  # objects whose overlaps an index keeps


def _chebyshev_distance(mask: np.ndarray) -> np.ndarray:
    """L(p) + 1 as float32 for a uint8 0/1 ``mask``, L(p) the largest k with the square
    [p − k, p + k]² inside it (outside the array counts as outside the mask); 0 off it."""
    padded = cv2.copyMakeBorder(mask, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0)
    return cv2.distanceTransform(padded, cv2.DIST_C, 3)[1:-1, 1:-1]


def _depth_at(mask: np.ndarray, at: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """``erosion_depth`` of ``mask`` (uint8, 0 or 1) read at the pixels ``at`` (row and column
    index arrays) alone, with one distance transform: f = 2L + 1, or 2L + 2 where the even
    square [p − L − 1, p + L]² also lies inside the mask (then L' = L), which one
    summed-area lookup per pixel tells."""
    L = _chebyshev_distance(mask)[at].astype(np.int64) - 1
    side = 2 * L + 2
    top, left = at[0] - L - 1, at[1] - L - 1
    inside = (top >= 0) & (left >= 0) & (L >= 0)
    r, c = np.where(inside, top, 0), np.where(inside, left, 0)
    r2, c2 = np.where(inside, top + side, 0), np.where(inside, left + side, 0)
    area = cv2.integral(mask, sdepth=cv2.CV_32S)
    ones = area[r2, c2] - area[r, c2] - area[r2, c] + area[r, c]
    even = inside & (ones == side * side)
    return np.maximum(2 * L + 1 + even, 0)


def erosion_depth(mask: np.ndarray) -> np.ndarray:
    """f(p): the largest side s of a square whose erosion (cv2.erode's anchor: the window
    [p − ⌊s/2⌋, p + s − 1 − ⌊s/2⌋]²) keeps pixel p; 0 off the mask. These windows nest as s
    grows, so p survives every side up to f(p) and none beyond it. An odd side 2k + 1 fits
    where the Chebyshev radius L(p) ≥ k; an even side 2k + 2 where also the square
    [p − k − 1, p + k]² does (``_depth_at``)."""
    mask = np.asarray(mask, dtype=bool).view(np.uint8)
    return _depth_at(mask, tuple(np.indices(mask.shape))).astype(np.int32)


def separating_squares(
    obj: np.ndarray, swept: np.ndarray, f_obj: np.ndarray, f_swept: np.ndarray
) -> tuple[int, int, int]:
    """D_5–D_7 of two meeting masks from their erosion depths (module docstring): the
    smallest square sides that separate them eroding O, G or both."""
    return (
        int(f_obj[swept].max(initial=0)) + 1,
        int(f_swept[obj].max(initial=0)) + 1,
        int(np.minimum(f_obj, f_swept).max(initial=0)) + 1,
    )


_POPCOUNT = np.array([bin(v).count("1") for v in range(256)], np.int64)


class EdgeIndex:
    """One graph's swept regions ready for whole-graph B and D: per camera the regions
    G(e_ij, c) bit-packed along image rows (8 pixels a byte, ``np.packbits``), |G| of every
    edge, and the moments where the graph has them. ``of`` keeps one per graph object."""

    def __init__(
        self,
        packed: Mapping[str, np.ndarray],
        width: int,
        moments: Mapping[str, np.ndarray] | None = None,
        arm: Mapping[str, np.ndarray] | None = None,
    ):
        self.packed = dict(packed)
        self.width = width
        self.moments = dict(moments) if moments is not None else None
        self.arm = dict(arm) if arm is not None else None
        self.sizes = {c: _POPCOUNT[p].reshape(len(p), -1).sum(axis=1) for c, p in packed.items()}
        self.num_edges = len(next(iter(self.packed.values())))
        self._recent: dict[tuple, np.ndarray] = {}  # overlaps of the last few objects

    @classmethod
    def from_cameras(cls, cameras: Mapping[str, object]) -> EdgeIndex:
        """From a graph's CameraPercepts (``swept`` (E, H, W) bool, moments optional)."""
        packed = {c: np.packbits(p.swept, axis=-1) for c, p in cameras.items()}
        width = next(iter(cameras.values())).swept.shape[-1]
        moments = {c: p.moments for c, p in cameras.items() if p.moments is not None}
        arm = {c: p.arm_moments for c, p in cameras.items() if p.arm_moments is not None}
        return cls(
            packed,
            width,
            moments if len(moments) == len(cameras) else None,
            arm if len(arm) == len(cameras) else None,
        )

    @classmethod
    def of(cls, graph) -> EdgeIndex:
        index = graph.__dict__.get("_edge_index")
        if index is None:
            index = graph.__dict__["_edge_index"] = cls.from_cameras(graph.cameras)
        return index

    def without_moments(self) -> EdgeIndex:
        """The same regions with no moments: no synchronous features (an ablation)."""
        if self.moments is None:
            return self
        index = self.__dict__.get("_without_moments")
        if index is None:
            index = self.__dict__["_without_moments"] = EdgeIndex(
                self.packed, self.width, None, self.arm
            )
        return index

    def overlaps(self, objects: Mapping[str, np.ndarray], camera: str) -> np.ndarray:
        """|O ∩ G(e, c)| for every edge e (read-only): G's bits gathered at O's pixels. A plan
        asks for the same object's twice (B, then D), so the last few answers are kept."""
        obj = objects.get(camera)
        if obj is None or not obj.any():
            none = np.zeros(self.num_edges, np.int64)
            none.setflags(write=False)
            return none
        key = (camera, obj.shape, np.packbits(obj).tobytes())
        if key not in self._recent:
            if len(self._recent) >= RECENT:
                self._recent.pop(next(iter(self._recent)))
            self._recent[key] = self._overlaps(obj, camera)
            self._recent[key].setflags(write=False)
        return self._recent[key]

    def _overlaps(self, obj: np.ndarray, camera: str) -> np.ndarray:
        packed = self.packed[camera]
        rows, cols = np.nonzero(obj)
        # The bytes holding O's pixels, each once, and which of their bits are O's.
        where, inverse = np.unique(rows * packed.shape[2] + (cols >> 3), return_inverse=True)
        bits = np.zeros(len(where), np.uint8)
        np.bitwise_or.at(bits, inverse, (128 >> (cols & 7)).astype(np.uint8))
        met = packed.reshape(len(packed), -1)[:, where] & bits
        return _POPCOUNT[met].sum(axis=1)

    def window(self, camera: str, edges: np.ndarray, rows: slice, cols: slice) -> np.ndarray:
        """G(e, c)[rows, cols] of ``edges``, unpacked: (len(edges), rows, cols) bool."""
        first, last = cols.start >> 3, ((cols.stop - 1) >> 3) + 1
        bits = np.unpackbits(self.packed[camera][edges, rows, first:last], axis=-1)
        offset = cols.start - 8 * first
        return bits[..., offset : offset + cols.stop - cols.start].astype(bool)

    def features(self, objects: Mapping[str, np.ndarray], cameras=None) -> list[frozenset[str]]:
        """``learning.features.edge_features`` of every edge for one object, over
        ``cameras`` (default all). Edges are grouped by which cameras their regions meet
        the object in; only edges meeting it in two cameras or more need their moments."""
        cameras = [c for c in (cameras or self.packed) if c in objects]
        code = np.zeros(self.num_edges, np.int64)
        for bit, c in enumerate(cameras):
            code |= (self.overlaps(objects, c) > 0).astype(np.int64) << bit
        arm = len(cameras)
        if self.arm is not None:
            code |= self._arm_contact(objects, cameras).astype(np.int64) << arm
        sets = {}
        for value in np.unique(code):
            b = frozenset(c for bit, c in enumerate(cameras) if value >> bit & 1)
            sets[int(value)] = b | {ARM_CONTACT} if value >> arm & 1 else b
        out = [sets[value] for value in code.tolist()]
        if self.moments is None:
            return out
        mask = (1 << arm) - 1
        seen = np.array([bin(v).count("1") for v in range(1 << arm)])
        several = np.flatnonzero(seen[code & mask] >= 2)
        if not len(several):
            return out
        covers = self._covers(objects, cameras, several, code[several])
        for e, cover in zip(several.tolist(), covers.tolist(), strict=True):
            if cover >= COVER:
                out[e] = out[e] | {SYNCHRONOUS, SYNCHRONOUS_COVER}
            elif cover > 0:
                out[e] = out[e] | {SYNCHRONOUS}
        return out

    def _covers(
        self, objects: Mapping[str, np.ndarray], cameras: list[str], edges: np.ndarray, code
    ) -> np.ndarray:
        """``learning.features.synchronous_cover`` of ``edges`` over the cameras of their B
        (bit k of ``code`` for ``cameras[k]``): per camera the share of the object's pixels
        with each moment's bit set, the least over B's cameras, the most over moments."""
        least = None
        for bit, c in enumerate(cameras):
            if not objects[c].any():  # then never in B
                continue
            rows, cols = np.nonzero(objects[c])
            codes = self.moments[c][edges[:, None], rows[None, :], cols[None, :]]  # (K, n)
            width = 8 * codes.dtype.itemsize
            bits = (codes[:, :, None] >> np.arange(width, dtype=codes.dtype)) & 1
            share = bits.mean(axis=1)  # (K, moments)
            share[(code >> bit & 1) == 0] = np.inf  # a camera outside B does not count
            least = share if least is None else np.minimum(least, share)
        return least.max(axis=1)

    def _arm_contact(self, objects: Mapping[str, np.ndarray], cameras) -> np.ndarray:
        """``learning.features.arm_contact`` of every edge over ``cameras``."""
        met, seen = None, 0
        for c, obj in objects.items():
            if c not in cameras or c not in self.arm or not obj.any():
                continue
            seen += 1
            rows, cols = np.nonzero(obj)
            parts = np.bitwise_or.reduce(self.arm[c][:, rows, cols], axis=1)
            met = parts if met is None else met & parts
        if seen < 2:
            return np.zeros(self.num_edges, bool)
        return met != 0

    def d_matrix(self, objects: Mapping[str, np.ndarray], cameras: list[str]) -> np.ndarray:
        """``learning.features.d_vector`` of every edge, one row per edge."""
        out = np.tile(np.tile(NO_OVERLAP, len(cameras)), (self.num_edges, 1))
        for k, c in enumerate(cameras):
            obj = objects.get(c)
            if obj is None or not obj.any():
                continue
            both = self.overlaps(objects, c)
            hit = np.flatnonzero(both)
            if not len(hit):
                continue
            n_obj, n_swept = int(obj.sum()), self.sizes[c][hit]
            b = both[hit].astype(float)
            block = out[hit, D_FEATURES * k : D_FEATURES * (k + 1)]
            block[:, 0] = b
            block[:, 1] = b / n_obj
            block[:, 2] = b / n_swept
            block[:, 3] = b / (n_obj + n_swept - b)
            block[:, 4:] = self._squares(obj, c, hit)
            out[hit, D_FEATURES * k : D_FEATURES * (k + 1)] = block
        return out

    def _squares(
        self, obj: np.ndarray, camera: str, edges: np.ndarray, margin: int | None = None
    ) -> np.ndarray:
        """D_5–D_7 of ``edges`` (each meeting the object), read on a window of ``margin``
        (default MARGIN) pixels around the object: all the edges' windows of G in one array,
        the windows apart by rows and columns off every mask, so that one distance transform
        serves all, and G's erosion depth read at the object's pixels only.

        A window cuts a square short only where it reaches the window's edge, and never makes
        one larger: every pixel of O lies at least ``margin`` inside the window (or the
        image's own edge), so the windowed Chebyshev radius L (``erosion_depth``) is the
        whole image's while it is at most margin − 1, and then so is L' ≤ L: the windowed
        f_G = max(2L + 1, 2L' + 2) is exact wherever it is ≤ 2 margin. Edges with a deeper
        f_G at the object are read again on a window twice as wide."""
        margin = margin or MARGIN
        h, w = obj.shape
        rows, cols = np.nonzero(obj)
        r0, r1 = max(rows.min() - margin, 0), min(rows.max() + margin + 1, h)
        c0, c1 = max(cols.min() - margin, 0), min(cols.max() + margin + 1, w)
        o = obj[r0:r1, c0:c1]
        f_o = erosion_depth(o)[o]  # (n,) at the object's pixels
        k, wh, ww = len(edges), r1 - r0, c1 - c0
        tiles = np.zeros((k, wh + 1, ww + 1), np.uint8)
        tiles[:, :wh, :ww] = self.window(camera, edges, slice(r0, r1), slice(c0, c1))
        stacked = tiles.reshape(k * (wh + 1), ww + 1)
        at = (np.arange(k)[:, None] * (wh + 1) + (rows - r0)[None, :], (cols - c0)[None, :])
        g_o = stacked[at].astype(bool)
        f_g = _depth_at(stacked, at)
        out = np.empty((k, 3))
        out[:, 0] = np.where(g_o, f_o[None, :], 0).max(axis=1) + 1
        out[:, 1] = f_g.max(axis=1) + 1
        out[:, 2] = np.minimum(f_g, f_o[None, :]).max(axis=1) + 1
        inner = r0 > 0 or r1 < h or c0 > 0 or c1 < w
        again = np.flatnonzero(f_g.max(axis=1) > 2 * margin) if inner else []
        if len(again):
            out[again] = self._squares(obj, camera, edges[again], 2 * margin)
        return out
