"""Synthetic Sonar 3D-15 range images built and packed with wlsonar's own protocol utilities."""

import io

import numpy as np
import pytest

wlsonar = pytest.importorskip("wlsonar")

from wlsonar import range_image_protocol as rip  # noqa: E402

from evade3d.geometry import heading  # noqa: E402
from evade3d.interop import wlsonar as adapter  # noqa: E402
from evade3d.interop.ros import RigidTransform  # noqa: E402


def _image(width=9, height=5, fov_h=90.0, fov_v=40.0, scale=0.004, seed=0, empty=0.3):
    rng = np.random.default_rng(seed)
    pixels = rng.integers(50, 3000, size=width * height)
    pixels[rng.random(width * height) < empty] = 0  # no echo
    return rip.RangeImage(
        header=rip.Header(sequence_id=7),
        speed_of_sound=1480.0,
        range=15.0,
        frequency=1200000,
        width=width,
        height=height,
        fov_horizontal=fov_h,
        fov_vertical=fov_v,
        image_pixel_scale=scale,
        image_pixel_data=pixels.tolist(),
    )


@pytest.mark.parametrize("protocol", list(rip.ProtocolVersion))
def test_points_equal_wlsonar_reference_after_a_packet_round_trip(protocol):
    img = _image()
    msg = adapter.decode_packet(rip.packb(img, protocol=protocol))
    pts = adapter.range_image_points(msg)
    ref = np.array([p for p in wlsonar.range_image_to_xyz(msg) if p is not None])
    assert pts.shape == ref.shape and pts.dtype == np.float64
    np.testing.assert_allclose(pts, ref, rtol=0, atol=1e-12)


def test_frame_convention_x_forward_y_right_z_down():
    w, h, r_px, scale = 9, 5, 1000, 0.01
    pixels = np.zeros(w * h, dtype=int)
    centre, right, row0 = 2 * w + 4, 2 * w + 8, 4
    pixels[[centre, right, row0]] = r_px
    img = rip.RangeImage(
        width=w,
        height=h,
        fov_horizontal=90.0,
        fov_vertical=40.0,
        image_pixel_scale=scale,
        image_pixel_data=pixels.tolist(),
    )
    pts = adapter.range_image_points(img)  # row-major: row0, centre, right
    r = r_px * np.float32(scale)
    np.testing.assert_allclose(pts[1], [r, 0.0, 0.0], atol=1e-12)  # centre pixel: straight ahead
    a = np.radians(45.0)
    np.testing.assert_allclose(pts[2], [r * np.cos(a), r * np.sin(a), 0.0], atol=1e-12)  # right
    e = np.radians(-20.0)  # row 0: pitch -fovV/2, below the axis: z > 0 (down)
    np.testing.assert_allclose(pts[0], [r * np.cos(e), 0.0, -r * np.sin(e)], atol=1e-12)
    assert pts[0, 2] > 0
    # a sonar tilted 30° down on the body: its axis points forward and down
    tilt = RigidTransform.from_xyz_rpy([0.2, 0.0, 0.1, 0.0, -np.radians(30.0), 0.0])
    body = adapter.range_image_points(img, mount=tilt)
    c = np.radians(30.0)
    np.testing.assert_allclose(body[1], [0.2 + r * np.cos(c), 0.0, 0.1 + r * np.sin(c)], atol=1e-12)
    # body -> NED with the vehicle's heading: body x goes along h(ψ, θ) (Eq. 13)
    world = adapter.points_in_world(pts[1:2], [1.0, 2.0, 3.0], 0.7, 0.2)
    np.testing.assert_allclose(
        world[0], np.array([1.0, 2.0, 3.0]) + r * heading(0.7, 0.2), atol=1e-12
    )


def test_range_limits_and_empty_image():
    img = _image(empty=0.0)
    pts = adapter.range_image_points(img, min_range=2.0, max_range=8.0)
    d = np.linalg.norm(pts, axis=1)
    assert len(pts) > 0 and d.min() >= 2.0 and d.max() <= 8.0
    empty = _image(empty=1.0)
    assert adapter.range_image_points(empty).shape == (0, 3)


def test_stream_of_packets_yields_range_images_only():
    imgs = [_image(seed=s) for s in range(3)]
    bitmap = rip.BitmapImageGreyscale8(width=4, height=2, image_pixel_data=bytes(8))
    buf = io.BytesIO()
    for m in (imgs[0], bitmap, imgs[1], imgs[2]):
        rip.pack(m, buf)
    buf.seek(0)
    got = list(adapter.read_range_images(buf))
    assert [g.header.sequence_id for g in got] == [7, 7, 7]
    assert [list(g.image_pixel_data) for g in got] == [list(i.image_pixel_data) for i in imgs]


def test_bad_packet_and_bad_image():
    data = bytearray(rip.packb(_image()))
    data[-1] ^= 0xFF  # break the CRC
    with pytest.raises(adapter.RangeImageError, match="CRC mismatch"):
        adapter.decode_packet(bytes(data))
    bad = rip.RangeImage(width=3, height=3, image_pixel_scale=0.01, image_pixel_data=[1, 2])
    with pytest.raises(adapter.RangeImageError, match="width·height pixels"):
        adapter.range_image_points(bad)
