"""Candidate search, Algorithms 1–3 and Section 5.3.

Candidates are generated in exactly the order the paper's loops visit them, so
"return the first safe one" is the first safe row; Algorithm 3's fewest-collisions
fallback is the first row attaining the minimum count.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evade3d.control.limits import TOLERANCE, SpeedWindow
from evade3d.geometry import FloatArray, rot_yaw_pitch


@dataclass(frozen=True)
class CandidateSet:
    """Candidate commands in search order.

    velocities : (m, 3) inertial frame; speed, yaw_offset (ψ0), pitch_offset (θ0) : (m,).
    """

    velocities: FloatArray
    speed: FloatArray
    yaw_offset: FloatArray
    pitch_offset: FloatArray

    def __len__(self) -> int:
        return len(self.speed)


def speeds(window: SpeedWindow, grid: int) -> FloatArray:
    """Algorithm 1, line 2: v0 = A, A + B/N, …, A + B (slow before fast).

    Computed as A + i·B/N rather than by accumulation, so A + B is never lost to rounding.
    """
    if window.width <= 0.0:
        return np.array([window.low])
    return window.low + window.width * np.arange(grid + 1) / grid


def yaw_offsets(turn_limit: float, grid: int) -> FloatArray:
    """0, then +jα·dt/N (right) and −jα·dt/N (left) for j = 1..N (Algorithm 1, lines 7–15)."""
    steps = turn_limit * np.arange(1, grid + 1) / grid
    return np.concatenate([[0.0], np.column_stack([steps, -steps]).ravel()])


def pitch_offsets(turn_limit: float, grid: int, depth_preference: int) -> FloatArray:
    """θ0 of Algorithm 2, line 4, ordered by Section 5.3.

    depth_preference : +1 when the designated depth is deeper than the vehicle (dive
    first: negative, nose-down pitch first — the paper's default order), −1 when
    shallower (positive pitch first, θ0 = α·dt down to above −α·dt), 0 for none.
    """
    i = np.arange(grid)
    if depth_preference < 0:
        return turn_limit - 2.0 * turn_limit * i / grid
    return -turn_limit + 2.0 * turn_limit * i / grid


@dataclass(frozen=True)
class DirectionGrid:
    """The (θ0, ψ0) pairs of a search in loop order, before the heading is applied.

    local : (k, 3) R(θ0)·R(ψ0)·(1, 0, 0) of every pair; keep : (k,) bool, the pairs within
    the turn limit (Eq. 6), and ``rows`` their indices; yaw_offset, pitch_offset : the
    kept pairs' offsets.
    """

    local: FloatArray
    keep: np.ndarray
    yaw_offset: FloatArray
    pitch_offset: FloatArray
    rows: np.ndarray  # np.flatnonzero(keep): faster to take than the mask


def direction_grid(pitches: FloatArray, yaws: FloatArray, turn_limit: float) -> DirectionGrid:
    """Every (θ0, ψ0) pair, pitch-major; those whose combined turn exceeds α·dt dropped."""
    t0, p0 = np.asarray(pitches)[:, None], np.asarray(yaws)[None, :]
    # R(θ0)·R(ψ0)·(1, 0, 0) = (cθ0·cψ0, sψ0, −sθ0·cψ0), for all pairs at once
    local = np.stack(
        np.broadcast_arrays(np.cos(t0) * np.cos(p0), np.sin(p0), -np.sin(t0) * np.cos(p0)), axis=-1
    ).reshape(-1, 3)
    yaw_offset = np.tile(yaws, len(pitches))
    pitch_offset = np.repeat(pitches, len(yaws))
    # Eq. (6) bounds the combined yaw+pitch turn: drop pitched candidates beyond α·dt.
    turn = np.arccos(np.clip(np.cos(pitch_offset) * np.cos(yaw_offset), -1.0, 1.0))
    keep = turn <= turn_limit + TOLERANCE
    return DirectionGrid(local, keep, yaw_offset[keep], pitch_offset[keep], np.flatnonzero(keep))


def grid_candidates(
    psi: float, theta: float, speed_values: FloatArray, grid: DirectionGrid
) -> CandidateSet:
    """R(ψ, θ)·R(θ0)·R(ψ0)·(v0, 0, 0) for every speed and kept pair of ``grid``, in loop
    order (speed outermost)."""
    velocities = grid_velocities(rot_yaw_pitch(psi, theta), speed_values, grid)
    return CandidateSet(
        velocities=velocities,
        speed=np.repeat(speed_values, len(grid.rows)),
        yaw_offset=np.tile(grid.yaw_offset, len(speed_values)),
        pitch_offset=np.tile(grid.pitch_offset, len(speed_values)),
    )


def grid_velocities(
    rot: FloatArray, speed_values: FloatArray, grid: DirectionGrid, out: FloatArray | None = None
) -> FloatArray:
    """(speeds × kept pairs, 3): each speed times each kept direction of ``grid`` turned by
    ``rot`` = R(ψ, θ), speed outermost; written into ``out`` (C-contiguous) if given."""
    dirs = (grid.local @ rot.T)[grid.rows]
    out = np.empty((len(speed_values) * len(dirs), 3)) if out is None else out
    np.multiply(speed_values[:, None, None], dirs, out=out.reshape(len(speed_values), -1, 3))
    return out


def build_candidates(
    psi: float,
    theta: float,
    speed_values: FloatArray,
    pitches: FloatArray,
    yaws: FloatArray,
    turn_limit: float,
) -> CandidateSet:
    """R(ψ, θ)·R(θ0)·R(ψ0)·(v0, 0, 0) for every (v0, θ0, ψ0) in loop order, within α·dt."""
    return grid_candidates(psi, theta, speed_values, direction_grid(pitches, yaws, turn_limit))


def algorithm1_candidates(
    psi: float, theta: float, window: SpeedWindow, turn_limit: float, grid: int
) -> CandidateSet:
    """Algorithm 1: change yaw only, at each speed from slow to fast, right before left."""
    return build_candidates(
        psi,
        theta,
        speeds(window, grid),
        np.array([0.0]),
        yaw_offsets(turn_limit, grid),
        turn_limit,
    )


def algorithm2_candidates(
    psi: float,
    theta: float,
    window: SpeedWindow,
    turn_limit: float,
    grid: int,
    depth_preference: int = 0,
) -> CandidateSet:
    """Algorithm 2: change pitch and yaw; pitch order by the designated depth (Sec. 5.3)."""
    return build_candidates(
        psi,
        theta,
        speeds(window, grid),
        pitch_offsets(turn_limit, grid, depth_preference),
        yaw_offsets(turn_limit, grid),
        turn_limit,
    )


def first_safe(counts: np.ndarray) -> int | None:
    """Index of the first candidate with col() == 0, or None."""
    hits = np.flatnonzero(counts == 0)
    return int(hits[0]) if len(hits) else None


def fewest_collisions(counts: np.ndarray) -> int:
    """Algorithm 3 (updateMin with strict <): the first candidate of minimum count."""
    return int(np.argmin(counts))
