"""The outline of a cloud (``perception/outline.py``) and the widening it takes.

A face that moves along itself is observed along its normal only; beyond its outline
the obstacle reaches by that unobserved motion (the aperture problem).
"""

from __future__ import annotations

import numpy as np
import pytest

from evade3d.config import BoxConfig, ControllerConfig, SonarConfig
from evade3d.perception.outline import outline_directions
from evade3d.perception.tracked import TrackedPerception
from evade3d.sonar import Sonar
from evade3d.world import World

R = 10.0
SENSOR = np.zeros(3)
SPACING = np.deg2rad(2.0)  # rad, beam spacing: 1.75 m at 50 m


def _face(rows: int, cols: int, hole: bool = False) -> np.ndarray:
    """A grid of points 1.75 m apart on the face x = 50 m, centred on the view axis."""
    y, z = np.meshgrid(np.arange(cols) - (cols - 1) / 2, np.arange(rows) - (rows - 1) / 2)
    keep = np.ones(y.shape, dtype=bool)
    if hole:
        keep &= ~((np.abs(y) < 2) & (np.abs(z) < 2))
    yz = np.column_stack([y[keep], z[keep]]) * 1.75
    return np.column_stack([np.full(len(yz), 50.0), yz])


def _outline(points, in_view=None):
    ranges = np.linalg.norm(points - SENSOR, axis=1)
    return outline_directions(points, SENSOR, ranges, SPACING, in_view=in_view)


def test_a_face_seen_head_on_has_its_border_as_outline_pointing_outward():
    points = _face(7, 9)
    d = _outline(points)
    on = np.linalg.norm(d, axis=1) > 0
    y, z = points[:, 1], points[:, 2]
    border = np.isclose(np.abs(y), np.abs(y).max()) | np.isclose(np.abs(z), np.abs(z).max())
    np.testing.assert_array_equal(on, border)
    np.testing.assert_allclose(np.linalg.norm(d[on], axis=1), 1.0)
    np.testing.assert_allclose(d[:, 0], 0.0, atol=1e-12)  # in the image plane
    assert np.all(np.einsum("ij,ij->i", d[on], points[on] - points.mean(axis=0)) > 0)
    right = on & np.isclose(y, y.max()) & ~np.isclose(np.abs(z), np.abs(z).max())
    np.testing.assert_allclose(d[right], [[0.0, 1.0, 0.0]] * int(right.sum()), atol=1e-9)


def test_the_rim_of_a_hole_is_not_outline():
    points = _face(9, 9, hole=True)
    on = np.linalg.norm(_outline(points), axis=1) > 0
    rim = (np.abs(points[:, 1]) < 4) & (np.abs(points[:, 2]) < 4)
    assert rim.sum() >= 8 and not on[rim].any()
    assert on.sum() == 32  # the outer border of a 9 x 9 grid


def test_where_the_field_of_view_cuts_a_face_there_is_no_outline():
    points = _face(7, 9)
    # the view ends 0.1 m beyond the face's right column, closer than a beam (1.75 m)
    d = _outline(points, in_view=lambda p, reach: p[:, 1] + reach < points[:, 1].max() + 0.1)
    on = np.linalg.norm(d, axis=1) > 0
    corner = np.isclose(np.abs(points[:, 2]), np.abs(points[:, 2]).max())  # also top, bottom
    cut = np.isclose(points[:, 1], points[:, 1].max()) & ~corner
    assert cut.sum() == 5 and not on[cut].any()
    assert on[np.isclose(points[:, 1], points[:, 1].min())].all()


@pytest.mark.parametrize("n", [0, 1])
def test_one_beam_has_no_outline(n):
    assert not _outline(_face(1, 1)[:n]).any()


def test_two_points_are_each_other_s_outline():
    points = _face(1, 2)
    d = _outline(points)
    np.testing.assert_allclose(d, [[0.0, -1.0, 0.0], [0.0, 1.0, 0.0]], atol=1e-12)


def test_a_column_of_beams_is_outline_all_along():
    d = _outline(_face(5, 1))  # collinear: the hull of the joggled points is a sliver
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)
    np.testing.assert_allclose(d[:, 0], 0.0, atol=1e-12)


DENSE = SonarConfig(
    horizontal_fov_deg=50.0, vertical_fov_deg=50.0, horizontal_rays=128, vertical_rays=128
)


def _face_pings(start_y: float, speed: float, motion: bool, outline: bool = True, pings=6):
    """``pings`` pings of a 30 x 20 m box face 58 m ahead moving along itself at ``speed``
    m/s: the perception, its last output and ping (``track_outline_motion=motion``)."""
    box = BoxConfig(
        shape="box", center=(60.0, start_y, 50.0), size=(4.0, 30.0, 20.0), velocity=(0, speed, 0)
    )
    world, sonar = World.from_configs([box]), Sonar(DENSE)
    cfg = ControllerConfig(track_outline=outline, track_outline_motion=motion)
    perc = TrackedPerception(cfg, R, DENSE)
    rng, q = np.random.default_rng(0), np.array([0.0, 0.0, 50.0])
    for k in range(pings):
        ping = sonar.ping(world, q, 0.0, 0.0, float(k), rng)
        out = perc.update(float(k), q, 0.0, 0.0, ping.points)
    assert len(out.details["track_states"]) == 1
    return perc, out, ping


def _crossing_face(outline: bool, start_y: float, then: str = "look"):
    """Six pings of the face of ``_face_pings`` moving at 4 m/s, its outline's motion not
    measured: the last ping's points and their widening (radius − r); ``then="away"``:
    and one more ping looking away, ``"coast"``: one missed ping, each 2 s later (the
    remembered or coasted points instead)."""
    perc, out, ping = _face_pings(start_y, 4.0, motion=False, outline=outline)
    q = np.array([0.0, 0.0, 50.0])
    velocity, covariance, _ = out.details["track_states"][0]
    assert abs(velocity[1]) < 0.5 and np.sqrt(covariance[1, 1]) > 2.0  # along: unobserved
    if then == "away":
        out = perc.update(7.0, q, np.pi, 0.0, np.empty((0, 3)))
        return out.points, out.radii - R
    if then == "coast":
        out = perc.coast(7.0, q, 0.0, 0.0)
        return out.points, out.radii - R
    return ping.points, out.radii[: len(ping.points)] - R


def test_a_face_moving_along_itself_is_widened_on_its_outline_only():
    points, widening = _crossing_face(True, start_y=-16.0)  # in view: y from -11 to 19 m
    y, z = points[:, 1], points[:, 2]
    wide = widening > R / 2
    leading, trailing = y > y.max() - 1.0, y < y.min() + 1.0
    inside = (np.abs(y - y.mean()) < 10.0) & (np.abs(z - 50.0) < 7.0)
    assert wide[leading].sum() >= 5 and wide[trailing].sum() >= 5
    assert not wide[inside].any() and widening[inside].max() < 1.0
    points, widening = _crossing_face(False, start_y=-16.0)
    assert widening.max() < 1.0  # the normal's σ alone


def test_a_face_cut_by_the_field_of_view_is_not_widened_at_the_cut():
    points, widening = _crossing_face(True, start_y=-8.0)  # its leading edge beyond the view
    y, z = points[:, 1], points[:, 2]
    cut = (y > y.max() - 1.0) & (np.abs(z - 50.0) < 7.0)
    assert cut.sum() > 50 and widening[cut].max() < 1.0
    assert (widening[y < y.min() + 1.0] > R / 2).sum() >= 5  # the trailing edge is


@pytest.mark.parametrize("then", ["away", "coast"])
def test_remembered_and_coasted_points_grow_on_the_outline_only(then):
    points, widening = _crossing_face(True, start_y=-16.0, then=then)
    leading = points[:, 1] > points[:, 1].max() - 2.0
    assert (widening[leading] > R + 5.0).sum() >= 3  # 2 s x min(2σ, 6 m/s) beyond r
    same, without = _crossing_face(False, start_y=-16.0, then=then)
    np.testing.assert_array_equal(same, points)
    assert without.max() < 5.0  # σ along the normal, grown while unseen
    assert np.all(widening >= without)
    assert np.mean(widening > without + 1.0) < 0.5  # most points are not on an outline


@pytest.mark.parametrize("start_y", [-16.0, -8.0])  # both edges in view; the trailing only
def test_a_face_moving_along_itself_has_that_motion_measured_from_its_outline(start_y):
    _, out, _ = _face_pings(start_y, 4.0, motion=True)
    velocity, covariance, _ = out.details["track_states"][0]
    assert abs(velocity[1] - 4.0) < 0.5 and np.sqrt(covariance[1, 1]) < 1.0
    _, out, _ = _face_pings(start_y, 4.0, motion=False)
    velocity, covariance, _ = out.details["track_states"][0]
    assert abs(velocity[1]) < 0.5 and np.sqrt(covariance[1, 1]) > 2.0


def test_a_still_face_is_not_moved_by_its_outline():
    _, out, _ = _face_pings(-16.0, 0.0, motion=True)
    velocity, covariance, _ = out.details["track_states"][0]
    assert np.abs(velocity).max() < 0.1 and np.sqrt(covariance[1, 1]) > 2.0  # nothing claimed


def _edge_clouds(lead: list[float], trail: list[float], tested: bool, occluded_lead=False):
    """Clouds 1 s apart of a 5 x 5 grid 1 m apart along y, its leading edge (max y) at
    ``lead`` and trailing edge at ``trail``, both on the outline; ``tested``: they had
    the occlusion test (``occluded_lead``: the leading edge failed it)."""
    from evade3d.perception.tracking import Cloud

    clouds = []
    for k, (a, b) in enumerate(zip(lead, trail, strict=True)):
        y = np.concatenate([np.linspace(b, a, 5)] * 5)
        z = np.repeat(np.arange(5.0), 5)
        points = np.column_stack([np.full(25, 50.0), y, z])
        outline = np.zeros((25, 3))
        outline[y == y.max(), 1], outline[y == y.min(), 1] = 1.0, -1.0
        occluded = None
        if tested:
            occluded = np.zeros(25, dtype=bool)
            occluded[y == y.max()] = occluded_lead
        clouds.append(Cloud(float(k), points, SENSOR, outline=outline, occluded=occluded))
    return clouds


def test_outline_motion_takes_agreeing_edges_or_one_tested_edge_and_nothing_still():
    from evade3d.perception.outline import outline_motion

    normal = np.array([[1.0], [0.0], [0.0]])  # the face's: observed
    moving = [0.0, 4.0, 8.0, 12.0]
    rigid = _edge_clouds([10.0 + y for y in moving], [y for y in moving], tested=False)
    dirs, speed, var = outline_motion(rigid, normal, 0.05)
    along = np.abs(dirs.T @ [0.0, 1.0, 0.0]) > 0.99
    assert along.sum() == 1 and abs(abs(speed[along][0]) - 4.0) < 1e-6 and var[along][0] < 0.5
    still = _edge_clouds([10.0] * 4, [0.0] * 4, tested=True)
    assert outline_motion(still, normal, 0.05)[1].size == 0
    torn = _edge_clouds([10.0 + y for y in moving], [0.0] * 4, tested=True)  # one edge moves
    assert outline_motion(torn, normal, 0.05)[1].size == 0
    hidden = _edge_clouds([30.0] * 4, [y for y in moving], tested=True, occluded_lead=True)
    dirs, speed, _ = outline_motion(hidden, normal, 0.05)  # the trailing edge alone
    assert speed.size == 1 and abs(abs(speed[0]) - 4.0) < 1e-6
    assert outline_motion(hidden, normal, 0.05, single=False)[1].size == 0
    untested = _edge_clouds([30.0] * 4, [y for y in moving], tested=False)
    for c in untested:  # the leading edge not on the outline (the view's border), untested
        c.outline[c.points[:, 1] == c.points[:, 1].max()] = 0.0
    assert outline_motion(untested, normal, 0.05)[1].size == 0


def test_an_edge_is_followed_over_the_newest_run_of_pings_only():
    # traced, dense gap 156 (sweep seed 1): a still wall's bottom edge seen at 18-21 s,
    # its window's sill at 46-47 s (another part in view), their slope a wall rising at
    # 6.2 m/s
    from evade3d.perception.outline import EDGE_GAP, outline_motion

    normal = np.array([[1.0], [0.0], [0.0]])
    clouds = _edge_clouds([10.0] * 3 + [4.0] * 3, [0.0] * 3 + [-6.0] * 3, tested=True)
    dirs, speed, _ = outline_motion(clouds, normal, 0.05)  # 1 s apart: the edges moved
    assert speed.size == 1 and abs(dirs[1, 0]) > 0.99 and speed[0] * dirs[1, 0] < -1.0
    for k, c in enumerate(clouds[3:]):
        c.time = 2.0 + EDGE_GAP + 0.5 + k  # the same clouds, the last three after a gap
    assert outline_motion(clouds, normal, 0.05)[1].size == 0


def test_an_edge_beside_a_nearer_obstacle_is_occluded_and_a_free_one_is_not():
    wall = BoxConfig(shape="box", center=(60.0, 0.0, 50.0), size=(4.0, 30.0, 20.0))
    pillar = BoxConfig(shape="box", center=(30.0, -9.0, 50.0), size=(4.0, 8.0, 40.0))
    world, sonar = World.from_configs([wall, pillar]), Sonar(DENSE)
    perc = TrackedPerception(ControllerConfig(), R, DENSE)
    q = np.array([0.0, 0.0, 50.0])
    ping = sonar.ping(world, q, 0.0, 0.0, 0.0, np.random.default_rng(0))
    perc.update(0.0, q, 0.0, 0.0, ping.points)
    far = max(perc.tracker.tracks, key=lambda tr: tr.clouds[-1].points[:, 0].mean())
    cloud = far.clouds[-1]
    on = np.abs(cloud.outline).sum(axis=1) > 0
    y = cloud.points[:, 1]
    beside = on & (y < y.min() + 1.0)  # the wall's hull edge where the pillar hides it
    free = on & (y > y.max() - 1.0)  # its own end at +15 m
    assert beside.sum() >= 3 and cloud.occluded[beside].all()
    assert free.sum() >= 3 and not cloud.occluded[free].any()


def test_the_edge_kernel_finds_each_cloud_s_extreme_and_its_spacing():
    from evade3d.perception import _kernels

    rng = np.random.default_rng(3)
    for _ in range(100):
        sizes = rng.integers(0, 12, size=int(rng.integers(1, 6)))
        points = rng.normal(size=(int(sizes.sum()), 3)) * 10.0
        outline = rng.normal(size=points.shape) * (rng.random((len(points), 1)) < 0.6)
        occluded = rng.random(len(points)) < 0.2
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        ends = np.cumsum(sizes)
        h, var, edge = _kernels.edge_positions(points, ends, outline, occluded, u, 0.5)
        for c, (start, stop) in enumerate(zip(ends - sizes, ends, strict=True)):
            own = points[start:stop]
            if len(own) < 2:
                assert not edge[c]
                continue
            i = int(np.argmax(own @ u))
            assert edge[c] == (outline[start + i] @ u > 0.0 and not occluded[start + i])
            if edge[c]:
                gap = np.delete(np.linalg.norm(own - own[i], axis=1), i).min()
                assert h[c] == pytest.approx(own[i] @ u)
                assert var[c] == pytest.approx(max(gap, 0.5) ** 2)


def test_the_hull_kernel_gives_scipy_s_hull():
    from scipy.spatial import ConvexHull

    from evade3d.perception import _kernels

    rng = np.random.default_rng(7)
    for trial in range(200):
        n = int(rng.integers(3, 60))
        flat = rng.normal(size=(n, 2)) * rng.uniform(0.1, 30.0, 2)
        if trial % 4 == 0:  # a grid: many collinear points on the hull
            flat = np.round(flat / 3.0) * 3.0 + 1e-3 * rng.normal(size=(n, 2)) * (trial % 8 == 0)
        try:
            hull = ConvexHull(flat)
        except Exception:  # degenerate draw (all on a line or a point)
            continue
        gap = -(flat @ hull.equations[:, :2].T + hull.equations[:, 2])
        distance, outward, area = _kernels.hull_outline(np.ascontiguousarray(flat))
        np.testing.assert_allclose(distance, np.maximum(gap.min(axis=1), 0.0), atol=1e-9)
        np.testing.assert_allclose(area, hull.volume, rtol=1e-9)
        np.testing.assert_allclose(np.linalg.norm(outward, axis=1), 1.0)
        facet = np.argmin(  # outward is the normal of a hull edge as near as the nearest
            np.linalg.norm(outward[:, None, :] - hull.equations[None, :, :2], axis=2), axis=1
        )
        np.testing.assert_allclose(outward, hull.equations[facet, :2], atol=1e-9)
        np.testing.assert_allclose(gap[np.arange(n), facet], gap.min(axis=1), atol=1e-9)
