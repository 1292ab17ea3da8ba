"""``perception = "tracked"``: segment, track, and give each point its obstacle's velocity.

Per ping: Euclidean clusters (``segmentation``) → with a stated smallest obstacle
(``min_obstacle_extent``), clusters too small to be one dropped as noise
(``segmentation.isolated_noise``, counted in ``details["noise_returns"]``) → tracks with a
constant-velocity filter fed by registration against each track's model (``tracking``)
→ the points the non-collision check uses:

* every point of the ping, with the velocity of its track;
* short-term memory: points of the last ``track_memory_time`` seconds
  (``track_static_memory_time`` for a track of known velocity, ``tracking.Track.known``)
  that are now outside the sonar's field of view (``Sonar.in_field_of_view``), moved with their
  track's velocity to the ping time. Their radius also grows by
  min(2·σ_n, ``max_obstacle_speed``) × age, σ_n the velocity standard deviation along
  the point's surface normal (``tracking``: its fitted normal, else that of its ping's
  local geometry, else the view direction): as for
  points in view, motion along a surface does not move it. Measured with σ_max (the
  largest in any direction) instead: a box seen only on its vertical faces keeps its
  vertical at the prior, so every remembered point grew by 6 m/s × age (radii to
  80 m, no safe candidate, 10 of 20 moving-crossing-box episodes collided). A track
  with no velocity estimate yet has v = 0 and σ = prior along every direction: its
  points stay where they were seen, grown by ``max_obstacle_speed`` × age, never moved
  with a made-up velocity (measured before that: remembered points of a sphere seen by
  one or two beams 36 m off it). ``coast`` (no ping) grows the same way. A track not
  seen at this ping keeps its newest points in memory for ``MISSED_TIME`` even where
  they are in view: in view is not in a beam, and a sparse sonar's beams (the paper's
  18° apart, 12 m at 40 m) miss an obstacle between them (measured: a crossing sphere
  seen by one beam, lost between beams at the next ping, hit 5 s later);
* radius r + min(2·σ_n·``track_widen_time``, r), σ_n the track's velocity standard
  deviation along the point's surface normal. That is the stated assumption for low
  confidence: a newly born track (velocity prior σ = max_obstacle_speed / 2 along every
  direction) gets r doubled; a converged one (σ_n of a few cm/s) about r + 1 m. Motion
  along a surface (σ large but tangent) does not widen, except on the cloud's outline
  (``outline``; ``track_outline``): there σ_n is the larger of the normal's and the
  outward direction's, in view and in memory, as the obstacle reaches beyond its outline
  by its motion along itself. Static faces too, whose motion along themselves no fit
  observes either: measured, paper-1 seed 0 found no safe candidate at 25 of its 44
  steps (the tunnel's mouth widened to 2r; none without the outline) and reached the
  goal; leaving static tracks out did worse with the dense sonar
  (100 gap episodes: 21 collisions against 3 with them, 10 without any outline).

The sensor model (beam spacing for the clustering distance, field of view for the
memory) is the paper's sonar unless ``use_sonar`` gives another (the simulator does).
"""

from __future__ import annotations

import copy

import numpy as np

from evade3d.config import ControllerConfig, SonarConfig
from evade3d.perception._validate import FloatArray
from evade3d.perception.base import Perceived
from evade3d.perception.kalman import VelocityKF
from evade3d.perception.registration import row_norms, unit_rows
from evade3d.perception.segmentation import (
    BeamGrid,
    body_rotation,
    euclidean_clusters,
    isolated_noise,
    renumbered,
)
from evade3d.perception.tracking import Cloud, Tracker, TrackerConfig, nearest, pieces, thin
from evade3d.sonar import Sonar

WIDEN_SIGMAS = 2.0
LOW_CONFIDENCE_WIDENING = 1.0  # m: points widened more than this are "low confidence"
MISSED_TIME = 2.0  # s: a track unseen this long keeps its newest points, even in view
MEMORY_VOXEL = 2.0  # m: memory keeps the newest point per voxel of this size


def ray_spacing(config: SonarConfig) -> float:
    """Angular spacing Δα [rad] of neighbouring beams: the coarser of the two axes."""
    return max(
        config.horizontal_fov / config.horizontal_rays, config.vertical_fov / config.vertical_rays
    )


def _normals_at(cloud: Cloud, points: FloatArray) -> FloatArray:
    """(n, 3) normals at this ping's points of a track; its stored ``cloud`` may hold only
    a subset of them (``tracking.MAX_TRACK_POINTS``): then each takes its nearest's."""
    if len(cloud.points) == len(points):
        return cloud.surface_normals()
    if cloud.normals is None:
        return unit_rows(points - cloud.sensor)
    if np.all(cloud.normals == cloud.normals[0]):  # one plane: every nearest has its normal
        return np.repeat(cloud.normals[:1], len(points), axis=0)
    return cloud.normals[nearest(cloud.points, points)[1]]


def _ping_std(kf: VelocityKF, cloud: Cloud, points: FloatArray) -> FloatArray:
    """``surface_std`` at this ping's points of a track (its newest ``cloud``): where the
    cloud holds a subset of them (``tracking.thin``), the outline is that subset's."""
    std = kf.std_along(_normals_at(cloud, points))
    if cloud.outline is None:
        return std
    rows = thin(np.arange(len(points)))  # the stored points' rows (``Tracker._cloud``)
    std[rows] = np.maximum(std[rows], kf.std_along(cloud.outline))
    return std


def surface_std(kf: VelocityKF, normals: FloatArray, outline: FloatArray | None) -> FloatArray:
    """(n,) the velocity std [m/s] that moves each point: along its normal, and on the
    outline also along its outward direction, the larger (``outline``)."""
    std = kf.std_along(normals)
    if outline is None:
        return std
    return np.maximum(std, kf.std_along(outline))


def _first_per_voxel(points: FloatArray, voxel: float) -> np.ndarray:
    """Index of the first point in each voxel, voxels in lexicographic order: what
    ``np.unique(floor(points / voxel), axis=0, return_index=True)`` gives, with the
    cells packed into one int64 key (``axis=0`` sorts rows, several times slower)."""
    if not len(points):
        return np.empty(0, dtype=np.int64)
    cell = np.floor(points / voxel).astype(np.int64)
    cell -= cell.min(axis=0)
    span = cell.max(axis=0) + 1
    key = (cell[:, 0] * span[1] + cell[:, 1]) * span[2] + cell[:, 2]
    return np.unique(key, return_index=True)[1]


def _per_ping_point(values: np.ndarray, kept: np.ndarray | None, fill) -> np.ndarray:
    """``values`` of the kept returns spread back over the ping's, ``fill`` elsewhere."""
    if kept is None:
        return values
    out = np.full((len(kept), *values.shape[1:]), fill, dtype=values.dtype)
    out[kept] = values
    return out


class FieldOfView:
    """``Sonar.in_field_of_view`` of ``sonar`` without its input checks: the rotation of
    each pose computed once (``body_rotation``), the angles in one numba call
    (``_kernels.in_view``: the sonar's arithmetic where an angle is within 1e-9 of its
    bound, a comparison of cosines elsewhere, the same booleans; measured: 30 against 13
    us for 600 points); ``compiled=False`` calls the sonar's. With ``reach`` (the outline's
    margin test, no sonar counterpart) it is ``_kernels.deep_in_view`` either way."""

    def __init__(self, sonar: Sonar, compiled: bool = True) -> None:
        self.sonar = sonar
        self.compiled = compiled

    def __call__(
        self,
        position: FloatArray,
        psi: float,
        theta: float,
        points: FloatArray,
        reach: FloatArray | None = None,
    ) -> np.ndarray:
        """``reach`` (n,) m: in view by at least that margin (``_kernels.deep_in_view``)."""
        if not self.compiled and reach is None:
            return self.sonar.in_field_of_view(position, psi, theta, points)
        from evade3d.perception import _kernels  # numba: imported on first use only

        cfg = self.sonar.config
        body = (points - position) @ body_rotation(psi, theta)
        half_h, half_v = cfg.horizontal_fov / 2.0, cfg.vertical_fov / 2.0
        if reach is not None:
            return _kernels.deep_in_view(body, cfg.range, half_h, half_v, reach)
        return _kernels.in_view(body, cfg.range, half_h, half_v)


class TrackedPerception:
    """Per-obstacle tracks; see the module docstring."""

    def __init__(
        self, config: ControllerConfig, safety_radius: float, sonar: SonarConfig | None = None
    ) -> None:
        self.config = config
        self.safety_radius = float(safety_radius)
        self.use_sonar(sonar or SonarConfig())

    def use_sonar(self, config: SonarConfig) -> None:
        """Model this sonar (beam spacing, field of view); forgets every track."""
        self.sonar = Sonar(config)
        self.in_field_of_view = FieldOfView(self.sonar)
        self._last_time = None  # time of the last ping (for the age of coasted data)
        cfg = self.config
        self.tracker = Tracker(
            TrackerConfig(
                ray_spacing=ray_spacing(config),
                max_speed=cfg.max_obstacle_speed,
                accel_std=cfg.track_accel_std,
                memory_time=cfg.track_memory_time,
                static_memory_time=cfg.track_static_memory_time,
                registration=cfg.track_registration,
                lag_steps=cfg.icp_lag_steps,
                noise=max(config.noise_std, 1e-3),
                outline=cfg.track_outline,
                outline_motion=cfg.track_outline and cfg.track_outline_motion,
                merge_velocity=cfg.track_merge_velocity,
            ),
            field_of_view=self.in_field_of_view,
        )

    def reset(self) -> None:
        self.tracker.reset()
        self._last_time: float | None = None

    def update(
        self, time: float, position: FloatArray, psi: float, theta: float, points: FloatArray
    ) -> Perceived:
        self._last_time = float(time)
        beams = BeamGrid.of_points(self.sonar.config, points, position, psi, theta)
        spacing = self.tracker.config.ray_spacing
        labels, k = euclidean_clusters(points, position, spacing, beams)
        extent = self.config.min_obstacle_extent
        kept = isolated_noise(points, position, labels, beams, spacing, extent)
        if kept is not None:  # ``min_obstacle_extent``: lone returns dropped as noise
            points = points[kept]
            labels, k = renumbered(labels[kept])
            beams = BeamGrid(beams.rows, beams.cols, beams.cell[kept])
        ids = self.tracker.step(time, position, points, labels, k, pose=(psi, theta), beams=beams)
        tracks = {tr.id: tr for tr in self.tracker.tracks}
        n = len(points)
        vel = np.zeros((n, 3))
        sigma = np.zeros(n)
        updates = np.zeros(n, dtype=np.int64)
        for tr, idx in self.tracker.seen:  # every point is of one of them
            vel[idx] = tr.velocity
            sigma[idx] = _ping_std(tr.kf, tr.clouds[-1], points[idx])
            updates[idx] = tr.updates
        dropped = 0 if kept is None else len(kept) - n
        mem_pts, mem_vel, mem_sigma, mem_reach = self._memory(time, position, psi, theta)
        all_pts = np.concatenate([points, mem_pts])
        all_vel = np.concatenate([vel, mem_vel])
        all_sigma = np.concatenate([sigma, mem_sigma])
        widen = np.minimum(
            WIDEN_SIGMAS * all_sigma * self.config.track_widen_time, self.safety_radius
        )
        widen[n:] += mem_reach
        low = int(np.count_nonzero(widen > LOW_CONFIDENCE_WIDENING))
        summary = vel[np.argmin(row_norms(points - position))] if n else np.zeros(3)
        status = f"tracked: {len(tracks)} tracks, {len(mem_pts)} remembered, {low} widened"
        if dropped:
            status += f", {dropped} lone returns dropped as noise"
        details = {
            "tracks": len(tracks),
            "remembered_points": len(mem_pts),
            "widened_points": low,
            "noise_returns": dropped,  # ``min_obstacle_extent``'s lone returns
            "max_widening": float(widen.max()) if len(widen) else 0.0,
            "assumption": (
                "points of low-confidence tracks: radius r + min(2σ_n·"
                f"{self.config.track_widen_time:g} s, r), σ_n along the normal"
                f"{', or along the outline where larger' if self.config.track_outline else ''}; "
                "velocity = track estimate; "
                "remembered points: radius + min(2σ_n, "
                f"{self.config.max_obstacle_speed:g} m/s) × age; a track without estimate "
                "is not moved"
            ),
            # per point of the ping, for evaluation (a dropped return: 0, 0 and -1)
            "point_velocities": _per_ping_point(vel, kept, 0.0),  # (n, 3)
            "point_track_updates": _per_ping_point(updates, kept, 0),  # (n,) fits of its track
            "point_track_ids": _per_ping_point(ids, kept, -1),
            "track_updates": updates,  # (k,) fits of each point's track, the ping's k first
            "track_states": {
                tr.id: (tr.velocity.copy(), tr.velocity_covariance.copy(), tr.confidence())
                for tr in tracks.values()
            },
        }
        return Perceived(
            points=all_pts,
            velocities=all_vel,
            radii=self.safety_radius + widen,
            velocity=summary,
            status=status,
            details=details,
        )

    def coast(self, time: float, position: FloatArray, psi: float, theta: float) -> Perceived:
        """No ping at ``time``. Every live track is predicted by a copy of its filter (the
        tracks themselves are left as they are: the next ping predicts over the whole gap);
        its newest points, and its older ones now out of view, are moved on with its
        velocity and widened as memory is: radius r + min(2σ_n·``track_widen_time``, r)
        + min(2σ_n, ``max_obstacle_speed``) × age, σ_n along each point's surface normal
        from the predicted covariance (motion along a surface does not move it)."""
        cfg = self.config
        pts, vel, widen, rank = [], [], [], []
        for tr in self.tracker.tracks:
            memory = self.tracker.memory_time(tr)
            if time - tr.last_seen > memory:
                continue  # would die at this ping
            kf = copy.deepcopy(tr.kf)
            kf.predict(time - tr.time)
            for i, cloud in enumerate(reversed(tr.clouds)):
                age = time - cloud.time
                if age > memory:
                    continue
                world = cloud.points + kf.v * age
                keep = np.ones(len(world), dtype=bool)
                if i:  # older clouds: only what the newest one cannot stand for
                    keep = ~self.in_field_of_view(position, psi, theta, world)
                m = int(keep.sum())
                if not m:
                    continue
                outline = None if cloud.outline is None else cloud.outline[keep]
                sig_n = surface_std(kf, cloud.surface_normals()[keep], outline)
                pts.append(world[keep])
                rank.append(i)
                vel.append(np.broadcast_to(kf.v, (m, 3)))
                speed = np.minimum(WIDEN_SIGMAS * sig_n, cfg.max_obstacle_speed)
                widen.append(
                    np.minimum(WIDEN_SIGMAS * sig_n * cfg.track_widen_time, self.safety_radius)
                    + speed * age
                )
        if pts:
            p, v, w = np.concatenate(pts), np.concatenate(vel), np.concatenate(widen)
            old = np.concatenate([np.full(len(a), i > 0) for i, a in zip(rank, pts, strict=True)])
            first = _first_per_voxel(p[old], MEMORY_VOXEL)
            keep = np.concatenate([np.flatnonzero(~old), np.flatnonzero(old)[first]])
            p, v, w = p[keep], v[keep], w[keep]  # newest points all kept, older ones thinned
        else:
            p, v, w = np.empty((0, 3)), np.empty((0, 3)), np.empty(0)
        age = 0.0 if self._last_time is None else float(time) - self._last_time
        summary = v[np.argmin(row_norms(p - position))] if len(p) else np.zeros(3)
        return Perceived(
            points=p,
            velocities=v,
            radii=self.safety_radius + w,
            velocity=summary,
            status=f"coasted: {len(self.tracker.tracks)} tracks predicted {age:.3g} s",
            details={
                "data_age": age,
                "coasted_points": len(p),
                "max_widening": float(w.max()) if len(w) else 0.0,
            },
        )

    def _memory(
        self, time: float, position: FloatArray, psi: float, theta: float
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Points of past pings now out of the field of view, moved to ``time``; with
        their velocity, σ_n and the reach [m] added to the radius (module docstring).
        Newest track and cloud first (the voxel thinning keeps each voxel's first)."""
        past = []
        for tr in reversed(self.tracker.tracks):
            limit = self.tracker.memory_time(tr)  # once per track: it asks Track.known
            recent = [c for c in reversed(tr.clouds) if c.time < time and time - c.time <= limit]
            past.append((tr, recent))
        past = [(tr, clouds) for tr, clouds in past if clouds]
        none = np.empty((0, 3)), np.empty((0, 3)), np.empty(0), np.empty(0)
        if not past:
            return none
        from evade3d.perception import _kernels  # numba: imported on first use only

        clouds = [c for _, cs in past for c in cs]
        counts = np.array([len(c.points) for c in clouds])
        per_track = np.array([tr.velocity for tr, _ in past])
        vel = np.repeat(per_track, [len(cs) for _, cs in past], axis=0)  # per cloud
        world, age = _kernels.moved_clouds(  # Track.now of each
            np.concatenate([c.points for c in clouds]),
            vel,
            np.array([time - c.time for c in clouds]),
            counts,
        )
        out = ~self.in_field_of_view(position, psi, theta, world)  # one test per ping
        seen_now = {tr.id for tr, _ in self.tracker.seen}
        missed = np.array(
            [
                i == 0 and tr.id not in seen_now and time - c.time <= MISSED_TIME
                for tr, cs in past
                for i, c in enumerate(cs)
            ]
        )
        out |= np.repeat(missed, counts)
        if not out.any():
            return none
        sizes = [sum(len(c.points) for c in cs) for _, cs in past]  # points per track
        normals = pieces(np.concatenate([c.surface_normals() for c in clouds]), sizes)
        outlines = [None] * len(past)
        if all(c.outline is not None for c in clouds):  # a Cloud's outline is optional
            outlines = pieces(np.concatenate([c.outline for c in clouds]), sizes)
        s_n = np.concatenate(
            [
                surface_std(tr.kf, n, o)
                for (tr, _), n, o in zip(past, normals, outlines, strict=True)
            ]
        )[out]
        p, v, a = world[out], np.repeat(vel, counts, axis=0)[out], age[out]
        reach = np.minimum(WIDEN_SIGMAS * s_n, self.config.max_obstacle_speed) * a
        keep = _first_per_voxel(p, MEMORY_VOXEL)
        return p[keep], v[keep], s_n[keep], reach[keep]
