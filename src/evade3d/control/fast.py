"""A fast Lemma 1 checker that decides exactly as the literal reference.

``FastChecker`` (``implementation = "fast"``) returns the same ``counts`` (col() capped
at maxColNum + 1) and the same ``first_safe`` index as ``safety.LemmaChecker``. It does
not approximate; it avoids work.

1. The points are binned into an octree of cells: voxels of side h·2^l (h = r_min / 2,
   levels l = 0 … L), one tree per velocity group (points assumed to move alike). A cell
   keeps its centroid c, the largest distance ρ of its points from c, its smallest and
   largest radius, its size and ν, the largest difference between a point's velocity and
   the cell's velocity u.
2. For candidate v the cell's segment is L(0, (v − u)·k_p·dt). By the triangle
   inequality every point p of the cell satisfies
   |dist(p, L_p) − dist(c, L)| <= ρ + ν·k_p·dt, so a cell is
   * *sure-fail* when dist(c, L) + ρ + ν·k_p·dt <= r_min − margin: all its points fail;
   * *sure-safe* when dist(c, L) − ρ − ν·k_p·dt > r_max + margin: none fails;
   * otherwise its children are classified, and at the finest level its points are
     tested one by one with the reference's own arithmetic (``segment_clearance_sq``), so
     a borderline point is decided bit for bit alike.
   The margin (>= 1 mm) is far above the float error of both computations.
3. col() only matters up to maxColNum + 1, and ``first_safe`` only up to one failing
   point: a candidate whose sure-fail cells already hold that many points leaves the
   traversal. ``first_safe`` walks the candidates in search order in growing batches and
   stops at the first batch holding a safe one.
4. Below ``_DENSE_PAIRS`` candidate-point pairs there is no tree: every pair's clearance
   comes from two matrix products (no (m, n, 3) arrays), and the pairs within the margin
   of their radius are recomputed with the reference's arithmetic.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from evade3d.control.safety import LemmaChecker, segment_clearance_sq
from evade3d.geometry import FloatArray, unique_rows

_SMALL_PAIRS = 2_000  # candidates × points below which the reference itself is faster
_DENSE_PAIRS = 400_000  # below this the dense matrix-product path beats the octree
_DENSE_CHUNK = 131_072  # candidate-point pairs per dense batch
_PAIR_ELEMENTS = 400_000  # candidate-point pairs tested exactly per numpy batch
_FIRST_BATCH = 32  # first_safe: candidates in the first batch (doubling up to _MAX_BATCH)
_MAX_BATCH = 1024
_COUNT_BATCH = 1024  # counts: candidates per traversal
_TOP_CELLS = 48  # the octree stops growing once a level has at most this many cells
_MAX_LEVELS = 10
_AXIS_BITS = 19  # Morton code bits per axis (3 × 19 = 57 bits)
_EXACT_GROUPS = 64  # up to this many distinct point velocities are grouped exactly
_VELOCITY_QUANTUM = 0.05  # m/s, velocity bins beyond that (ν > 0 then widens the test)


class FastChecker(LemmaChecker):
    """The reference's decisions with octree pruning and early exit (see the module doc)."""

    name = "fast"
    _tree: _Octree | None = None  # built on first use, once per step
    _compiled_tree = False  # numpy builds the octree (compiled.CompiledChecker: numba)
    _small_pairs = _SMALL_PAIRS  # up to this many pairs the reference decides

    def counts(self, candidates: FloatArray) -> np.ndarray:
        """col() of Algorithm 4 for each candidate (capped at maxColNum + 1)."""
        candidates = np.asarray(candidates, dtype=float)
        if len(self.points) == 0:
            return np.zeros(len(candidates), dtype=np.int64)
        if len(self.points) * len(candidates) <= self._small_pairs:
            return super().counts(candidates)
        out = np.empty(len(candidates), dtype=np.int64)
        for lo in range(0, len(candidates), _COUNT_BATCH):
            out[lo : lo + _COUNT_BATCH] = self._capped_counts(
                candidates[lo : lo + _COUNT_BATCH], self.max_count + 1
            )
        return out

    def safe_mask(self, candidates: FloatArray) -> np.ndarray:
        """(m,) bool, as the reference; a candidate leaves at its first failing point."""
        candidates = np.asarray(candidates, dtype=float)
        if len(self.points) == 0:
            return np.ones(len(candidates), dtype=bool)
        if len(self.points) * len(candidates) <= self._small_pairs:
            return super().safe_mask(candidates)
        out = np.empty(len(candidates), dtype=bool)
        for lo in range(0, len(candidates), _COUNT_BATCH):
            out[lo : lo + _COUNT_BATCH] = (
                self._capped_counts(candidates[lo : lo + _COUNT_BATCH], 1) == 0
            )
        return out

    def first_safe(self, candidates: FloatArray) -> int | None:
        """Index of the first candidate that meets the requirement for every point."""
        candidates = np.asarray(candidates, dtype=float)
        if len(candidates) == 0:
            return None
        if len(self.points) == 0:
            return 0
        if len(self.points) * len(candidates) <= self._small_pairs:
            return super().first_safe(candidates)
        lo, batch = 0, _FIRST_BATCH
        while lo < len(candidates):
            hits = np.flatnonzero(self._capped_counts(candidates[lo : lo + batch], 1) == 0)
            if len(hits):
                return lo + int(hits[0])
            lo += batch
            batch = min(2 * batch, _MAX_BATCH)
        return None

    # -- internals ---------------------------------------------------------------

    def _octree(self) -> _Octree:
        if self._tree is None:
            self._tree = _Octree.build(
                self.points - self.position,
                self.point_velocities,
                self.radii,
                self.horizon,
                compiled=self._compiled_tree,
            )
        return self._tree

    def _capped_counts(self, cands: FloatArray, need: int) -> np.ndarray:
        """min(col(v), need) for each row of ``cands``, exactly as the reference."""
        if len(cands) * len(self.points) <= _DENSE_PAIRS:
            return np.minimum(self._dense_counts(cands), need)
        tree = self._octree()
        m = len(cands)
        count = np.zeros(m)
        top = tree.levels[-1]
        rows = np.repeat(np.arange(m), top.num_cells)
        cols = np.tile(np.arange(top.num_cells), m)
        for depth in range(len(tree.levels) - 1, -1, -1):
            level = tree.levels[depth]
            sure, maybe = level.classify(cands, rows, cols, self.horizon, tree.margin)
            if sure.any():
                count += np.bincount(rows[sure], weights=level.size[cols[sure]], minlength=m)
            keep = maybe & (count[rows] < need)
            rows, cols = rows[keep], cols[keep]
            if len(rows) == 0:
                break
            if depth > 0:
                rows, cols = level.children(rows, cols)
            else:
                count += self._leaf_counts(cands, rows, cols, level, m)
        return np.minimum(count, need).astype(np.int64)

    def _dense_counts(self, cands: FloatArray) -> np.ndarray:
        """col(v) of every row of ``cands`` by matrix products; borderline pairs exactly."""
        rel = self.points - self.position
        vo, h = self.point_velocities, self.horizon
        pp = np.einsum("nk,nk->n", rel, rel)
        p_vo = np.einsum("nk,nk->n", rel, vo)
        vo_vo = np.einsum("nk,nk->n", vo, vo)
        r2 = self.radii * self.radii
        scale = float(np.sqrt(pp.max())) + h * (
            float(np.abs(cands).max(initial=0.0)) + float(np.sqrt(vo_vo.max()))
        )
        tol = 1e-9 * scale * scale + 1e-9  # far above the float error of either form
        out = np.empty(len(cands), dtype=np.int64)
        step = max(1, _DENSE_CHUNK // len(rel))
        for lo in range(0, len(cands), step):
            c = cands[lo : lo + step]
            pd = (c @ rel.T - p_vo) * h  # p·d, d = (v − v_O)·k_p·dt
            dd = (np.einsum("bk,bk->b", c, c)[:, None] - 2.0 * (c @ vo.T) + vo_vo) * (h * h)
            dd = np.maximum(dd, 0.0)
            with np.errstate(invalid="ignore", divide="ignore"):
                s = np.where(dd > 0.0, np.clip(pd / dd, 0.0, 1.0), 0.0)
            clear = pp - s * (2.0 * pd - s * dd)
            fails = clear <= r2
            border = np.abs(clear - r2) <= tol
            if border.any():
                b_rows, b_cols = np.nonzero(border)
                fails[b_rows, b_cols] = self._exact(c[b_rows], b_cols)
            out[lo : lo + step] = fails.sum(axis=1)
        return out

    def _leaf_counts(
        self, cands: FloatArray, rows: np.ndarray, cols: np.ndarray, level: _Level, m: int
    ) -> np.ndarray:
        """Failing points of the given (candidate, finest cell) pairs, per candidate."""
        out = np.zeros(m)
        n_pts = level.count[cols]
        ends = np.cumsum(n_pts)
        cuts = np.searchsorted(ends, np.arange(0, ends[-1], _PAIR_ELEMENTS), side="right")
        cuts = np.append(np.unique(cuts), len(cols))
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            pair_rows = np.repeat(rows[a:b], n_pts[a:b])
            first = np.repeat(level.start[cols[a:b]] - (ends[a:b] - n_pts[a:b]), n_pts[a:b])
            idx = self._octree().order[first + np.arange(len(pair_rows)) + ends[a] - n_pts[a]]
            fails = self._exact(cands[pair_rows], idx)
            out += np.bincount(pair_rows[fails], minlength=m)
        return out

    def _exact(self, cands: FloatArray, idx: np.ndarray) -> np.ndarray:
        """The reference's test for candidate-point pairs (one candidate row per point)."""
        rel = self.points[idx] - self.position
        disp = (cands - self.point_velocities[idx]) * self.horizon
        clear = segment_clearance_sq(rel, disp[None, :, :])[0]
        return clear <= self.radii[idx] * self.radii[idx]


@dataclass(frozen=True, eq=False)
class _Level:
    """The cells of one octree level, with the bounds used by the pruning tests."""

    start: np.ndarray  # (C,) first point of the cell, into the sorted order
    count: np.ndarray  # (C,) int, points
    size: FloatArray  # (C,) float, points
    centre: FloatArray  # (C, 3) centroid, relative to the vehicle
    centre_sq: FloatArray  # (C,)
    velocity: FloatArray  # (C, 3) the cell's velocity u
    slack: FloatArray  # (C,) ρ + ν·k_p·dt
    r_min: FloatArray
    r_max: FloatArray
    child_first: np.ndarray  # (C,) first cell of the level below (unused at level 0)
    child_count: np.ndarray

    @property
    def num_cells(self) -> int:
        return len(self.start)

    def classify(
        self,
        cands: FloatArray,
        rows: np.ndarray,
        cols: np.ndarray,
        horizon: float,
        margin: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Sure-fail and undecided masks of (candidate row, cell) pairs."""
        d = (cands[rows] - self.velocity[cols]) * horizon
        c = self.centre[cols]
        pd = np.einsum("ij,ij->i", d, c)
        dd = np.einsum("ij,ij->i", d, d)
        with np.errstate(invalid="ignore", divide="ignore"):
            s = np.where(dd > 0.0, np.clip(pd / dd, 0.0, 1.0), 0.0)
        dist = np.sqrt(np.maximum(self.centre_sq[cols] - 2.0 * s * pd + s * s * dd, 0.0))
        slack = self.slack[cols] + margin
        sure = dist + slack <= self.r_min[cols]
        maybe = ~sure & (dist - slack <= self.r_max[cols])
        return sure, maybe

    def children(self, rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(candidate row, child cell) pairs for every child of each given pair."""
        n = self.child_count[cols]
        ends = np.cumsum(n)
        offsets = np.arange(ends[-1]) - np.repeat(ends - n, n)
        return np.repeat(rows, n), np.repeat(self.child_first[cols], n) + offsets


@dataclass(frozen=True, eq=False)
class _Octree:
    order: np.ndarray  # point indices sorted so that every cell is a contiguous run
    levels: tuple[_Level, ...]  # finest first
    margin: float

    @classmethod
    def build(
        cls,
        rel: FloatArray,
        velocities: FloatArray,
        radii: FloatArray,
        horizon: float,
        compiled: bool = False,
    ) -> _Octree:
        """``compiled``: the velocity groups and the cells' bounds from numba kernels
        (``_kernels.row_ids``, ``_kernels.cell_stats``; the compiled checker's choice):
        the same groups, numbered otherwise, and the same bounds to rounding."""
        stats = cell_stats
        if compiled:
            from evade3d.control import _kernels  # numba: imported on first use only

            stats = _kernels.cell_stats
        group, group_velocity = _velocity_groups(velocities, compiled)
        low = rel.min(axis=0)
        extent = float((rel.max(axis=0) - low).max())
        h = max(float(radii.min()) / 2.0, extent / 2.0**_AXIS_BITS * (1.0 + 1e-9), 1e-6)
        vox = np.minimum(np.floor((rel - low) / h).astype(np.int64), 2**_AXIS_BITS - 1)
        code = _morton(vox)
        order = np.lexsort((code, group)) if len(group_velocity) > 1 else np.argsort(code)
        code, group = code[order], group[order]
        p, r = rel[order], radii[order]
        v = np.asarray(velocities, dtype=float)[order]
        levels: list[_Level] = []
        below: np.ndarray | None = None
        for depth in range(_MAX_LEVELS):
            key = code >> np.int64(3 * depth)
            new = np.concatenate(([True], (key[1:] != key[:-1]) | (group[1:] != group[:-1])))
            start = np.flatnonzero(new)
            levels.append(
                _level(start, p, r, v, group_velocity[group[start]], horizon, below, stats)
            )
            below = start
            if len(start) <= _TOP_CELLS or 3 * (depth + 1) >= 3 * _AXIS_BITS:
                break
        scale = float(np.abs(rel).max()) + horizon * (
            float(np.abs(group_velocity).max(initial=0.0)) + 100.0
        )
        return cls(order=order, levels=tuple(levels), margin=1e-3 + 1e-7 * scale)


def cell_stats(
    start: np.ndarray, p: FloatArray, r: FloatArray, v: FloatArray, u: FloatArray, horizon: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """(centre, slack ρ + ν·k_p·dt, r_min, r_max) of the cells starting at ``start``
    (sorted points p with radii r and velocities v; u the cells' velocities)."""
    n = len(p)
    count = np.diff(np.append(start, n))
    centre = np.add.reduceat(p, start, axis=0) / count[:, None]
    cell_of = np.repeat(np.arange(len(start)), count)
    spread = np.maximum.reduceat(np.linalg.norm(p - centre[cell_of], axis=1), start)
    nu = np.maximum.reduceat(np.linalg.norm(v - u[cell_of], axis=1), start)
    return (
        centre,
        spread + nu * horizon,
        np.minimum.reduceat(r, start),
        np.maximum.reduceat(r, start),
    )


def _level(
    start: np.ndarray,
    p: FloatArray,
    r: FloatArray,
    v: FloatArray,
    u: FloatArray,
    horizon: float,
    below: np.ndarray | None,
    stats: Callable[..., tuple[FloatArray, FloatArray, FloatArray, FloatArray]],
) -> _Level:
    centre, slack, r_min, r_max = stats(start, p, r, v, u, horizon)
    count = np.diff(np.append(start, len(p)))
    if below is None:
        child_first = child_count = np.zeros(len(start), dtype=np.int64)
    else:
        child_first = np.searchsorted(below, start)
        child_count = np.diff(np.append(child_first, len(below)))
    return _Level(
        start=start,
        count=count,
        size=count.astype(float),
        centre=centre,
        centre_sq=np.einsum("ij,ij->i", centre, centre),
        velocity=u,
        slack=slack,
        r_min=r_min,
        r_max=r_max,
        child_first=child_first,
        child_count=child_count,
    )


def _spread_bits(x: np.ndarray) -> np.ndarray:
    """Every bit of a 21-bit integer moved to every third position (Morton code)."""
    x = x.astype(np.uint64)
    for shift, mask in (
        (32, 0x1F00000000FFFF),
        (16, 0x1F0000FF0000FF),
        (8, 0x100F00F00F00F00F),
        (4, 0x10C30C30C30C30C3),
        (2, 0x1249249249249249),
    ):
        x = (x | (x << np.uint64(shift))) & np.uint64(mask)
    return x


def _morton(vox: np.ndarray) -> np.ndarray:
    """(n,) int64 Z-order code of (n, 3) voxel indices: octree cells are contiguous runs."""
    code = (
        (_spread_bits(vox[:, 0]) << np.uint64(2))
        | (_spread_bits(vox[:, 1]) << np.uint64(1))
        | _spread_bits(vox[:, 2])
    )
    return code.astype(np.int64)


def _velocity_groups(
    velocities: FloatArray, compiled: bool = False
) -> tuple[np.ndarray, FloatArray]:
    """(n,) group index and (G, 3) velocity of each group.

    Identical velocities form a group (one broadcast velocity: a single group); beyond
    ``_EXACT_GROUPS`` distinct ones, velocities are binned and each bin takes the
    velocity of its first point (the cells' ν then covers the difference).
    ``compiled``: grouped by a hash of the bits (``_kernels.row_ids``, groups in order of
    first appearance, and −0.0 apart from 0.0), not by sorting.
    """
    n = len(velocities)
    v = np.asarray(velocities, dtype=float)
    if v.strides[0] == 0 or bool(np.all(v == v[0])):
        return np.zeros(n, dtype=np.int64), v[:1].copy()
    if compiled:
        from evade3d.control import _kernels  # numba: imported on first use only

        v = np.ascontiguousarray(v)
        ids = np.empty(n, dtype=np.int64)
        count = _kernels.row_ids(v.view(np.int64), ids, _EXACT_GROUPS)
        if count > _EXACT_GROUPS:
            count = _kernels.row_ids(np.floor(v / _VELOCITY_QUANTUM).astype(np.int64), ids, n)
        first = np.full(count, n, dtype=np.int64)
        np.minimum.at(first, ids, np.arange(n))
        return ids, v[first]
    first, inverse, _ = unique_rows(v)
    if len(first) <= _EXACT_GROUPS:
        return inverse, v[first]
    first, inverse, _ = unique_rows(np.floor(v / _VELOCITY_QUANTUM).astype(np.int64))
    return inverse, v[first]
