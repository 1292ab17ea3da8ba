"""A compiled Lemma 1 checker (numba) that decides exactly as the literal reference.

``CompiledChecker`` (``implementation = "compiled"``) walks the same octree as
``FastChecker`` (``fast.py``: cells with centroid, spread and velocity bounds), but one
candidate at a time in compiled code: a depth-first traversal that stops as soon as the
candidate's failing points reach the cap (maxColNum + 1 for ``counts``, 1 for
``safe_mask``), with no (candidate, cell) pair arrays. Small clouds skip the tree: the
points, nearest first, are tested one by one until the cap. Each point is tested with
the reference's own arithmetic in the same order of operations (``segment_clearance_sq``,
no fused multiply-add), so a borderline point is decided bit for bit alike.

The kernels are in ``_kernels.py``: numba is imported, and they are compiled (or loaded
from numba's on-disk cache), on first use only.
"""

from __future__ import annotations

import numpy as np

from evade3d.control.fast import FastChecker, _Octree
from evade3d.geometry import FloatArray

_TREE_POINTS = 256  # above this many points the traversal uses the octree


class CompiledChecker(FastChecker):
    """The reference's decisions from compiled kernels (see the module doc)."""

    name = "compiled"
    _compiled_tree = True  # the octree's groups and bounds from the kernels too
    _small_pairs = 0  # the kernels beat the reference's numpy at every size
    _flat: tuple | None = None

    def _capped_counts(self, cands: FloatArray, need: int) -> np.ndarray:
        from evade3d.control import _kernels  # numba: imported on first use only

        cands = np.ascontiguousarray(cands, dtype=float)
        out = np.empty(len(cands), dtype=np.int64)
        if len(self.points) <= _TREE_POINTS:
            rel, vo, r2 = self._nearest_first()
            _kernels.brute_counts(cands, rel, vo, r2, float(self.horizon), int(need), out)
            return out
        _kernels.tree_counts(
            cands, float(self.horizon), self._octree().margin, *self._flat_tree(), int(need), out
        )
        return out

    def traversal(self) -> tuple:
        """``_kernels.tree_counts``'s arguments from h to r2, which ``_capped_counts``
        passes: the flattened octree, or for a small cloud one cell that is never pruned
        (infinite slack) holding the points nearest first, tested as ``brute_counts``
        tests them."""
        h = float(self.horizon)
        if len(self.points) > _TREE_POINTS:
            return (h, self._octree().margin, *self._flat_tree())
        rel, vo, r2 = self._nearest_first()
        one, none = np.ones(1), np.zeros(1, dtype=np.int64)
        cell = (np.zeros((1, 3)), np.zeros((1, 3)), np.array([np.inf]), one, one)
        count = np.array([len(rel)], dtype=np.int64)
        return (h, 0.0, none, *cell, np.array([float(len(rel))]), none, none, none, count,
                rel, vo, r2)  # fmt: skip

    def _nearest_first(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        if self._flat is None:
            rel = self.points - self.position
            order = np.argsort(np.einsum("nk,nk->n", rel, rel) - self.radii**2, kind="stable")
            vo = np.broadcast_to(self.point_velocities, rel.shape)
            self._flat = (
                np.ascontiguousarray(rel[order]),
                np.ascontiguousarray(vo[order], dtype=float),
                np.ascontiguousarray(self.radii[order] ** 2),
            )
        return self._flat

    def _flat_tree(self) -> tuple:
        """The octree's levels as one array per field, cells of all levels end to end."""
        if self._flat is None:
            t: _Octree = self._octree()
            offsets = np.cumsum([0] + [lv.num_cells for lv in t.levels])
            cat = np.concatenate
            child_first = [np.zeros(t.levels[0].num_cells, dtype=np.int64)]
            child_count = [np.zeros(t.levels[0].num_cells, dtype=np.int64)]
            for d in range(1, len(t.levels)):
                child_first.append(t.levels[d].child_first + offsets[d - 1])
                child_count.append(t.levels[d].child_count)
            leaf_start = cat(
                [t.levels[0].start] + [np.zeros(lv.num_cells, np.int64) for lv in t.levels[1:]]
            )
            leaf_count = cat(
                [t.levels[0].count] + [np.zeros(lv.num_cells, np.int64) for lv in t.levels[1:]]
            )
            rel = (self.points - self.position)[t.order]
            vo = np.broadcast_to(self.point_velocities, rel.shape)[t.order]
            self._flat = (
                np.arange(offsets[-2], offsets[-1], dtype=np.int64)[::-1].copy(),
                np.ascontiguousarray(cat([lv.centre for lv in t.levels])),
                np.ascontiguousarray(cat([lv.velocity for lv in t.levels]), dtype=float),
                cat([lv.slack for lv in t.levels]),
                cat([lv.r_min for lv in t.levels]),
                cat([lv.r_max for lv in t.levels]),
                cat([lv.size for lv in t.levels]),
                cat(child_first).astype(np.int64),
                cat(child_count).astype(np.int64),
                leaf_start.astype(np.int64),
                leaf_count.astype(np.int64),
                np.ascontiguousarray(rel),
                np.ascontiguousarray(vo, dtype=float),
                np.ascontiguousarray(self.radii[t.order] ** 2),
            )
        return self._flat
