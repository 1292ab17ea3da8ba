"""Water Linked Sonar 3D-15 range images -> objectPoints, with the ``wlsonar`` package.

The sonar streams Range Image Protocol packets (``RIP1``/``RIP2``, one protobuf message
each); a ``RangeImage`` holds ``height`` rows of ``width`` pixels, each the range to the
strongest reflection in units of ``image_pixel_scale`` metres (0 = no echo).

Frames
------
Sonar frame (Water Linked's integration API): right-handed, x forward, y right, z down,
origin on the backplate between the mounting screws. Pixel ``(px, py)`` looks along
yaw = (px / (width − 1))·fovH − fovH/2 and pitch = (py / (height − 1))·fovV − fovV/2
(``fov_*`` in degrees), and a range r gives
(r·cos(pitch)·cos(yaw), r·cos(pitch)·sin(yaw), −r·sin(pitch)), the formula of
``wlsonar.range_image_to_xyz``: yaw is positive to the right, pitch positive up.

Vehicle (body) frame of evade3d: x forward, y right, z down, the same axes. So a sonar
mounted at the body origin looking forward needs no transform; any other mounting is
``mount = T_body_sonar`` (``RigidTransform``, e.g. ``from_xyz_rpy([x, y, z, 0, -tilt, 0])``
for a sonar tilted down by ``tilt``: pitch about y, nose-up positive).
``points_in_world`` then maps body points into the NED frame with the vehicle's pose
r(ψ, θ), which the controller expects.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any, BinaryIO

import numpy as np
from numpy.typing import ArrayLike

from evade3d.errors import Evade3dError
from evade3d.geometry import FloatArray, rot_yaw_pitch
from evade3d.interop._deps import require
from evade3d.interop.ros import RigidTransform


class RangeImageError(Evade3dError):
    """A range image or packet that cannot be turned into points."""


def _protocol() -> Any:
    return require("wlsonar.range_image_protocol", "sonar", "reading Sonar 3D-15 range images")


def range_image_points(
    image: Any,
    mount: RigidTransform | None = None,
    min_range: float = 0.0,
    max_range: float | None = None,
) -> FloatArray:
    """(n, 3) float64 points of a ``RangeImage`` in the vehicle frame (x fwd, y right, z down).

    Pixels without an echo (0) are skipped, and so are ranges below ``min_range`` or above
    ``max_range`` [m]. Rows are in image order (row-major), as the pixels.
    """
    w, h = int(image.width), int(image.height)
    data = np.asarray(image.image_pixel_data, dtype=np.float64)
    if w < 2 or h < 2 or data.shape != (w * h,):
        raise RangeImageError(
            f"range image {w} x {h} with {data.size} pixels: need width, height >= 2 and "
            "width·height pixels"
        )
    scale = float(image.image_pixel_scale)
    if not (np.isfinite(scale) and scale > 0):
        raise RangeImageError(f"range image pixel scale must be positive, got {scale}")
    fov_h, fov_v = np.radians(float(image.fov_horizontal)), np.radians(float(image.fov_vertical))
    px, py = np.arange(w * h) % w, np.arange(w * h) // w
    yaw = (px / (w - 1)) * fov_h - fov_h / 2
    pitch = (py / (h - 1)) * fov_v - fov_v / 2
    r = data * scale
    keep = (data > 0) & (r >= min_range)
    if max_range is not None:
        keep &= r <= max_range
    r, yaw, pitch = r[keep], yaw[keep], pitch[keep]
    pts = np.column_stack(
        [r * np.cos(pitch) * np.cos(yaw), r * np.cos(pitch) * np.sin(yaw), -r * np.sin(pitch)]
    )
    return mount.apply(pts) if mount is not None else pts


def points_in_world(
    points_body: ArrayLike, position: ArrayLike, yaw: float, pitch: float
) -> FloatArray:
    """Body-frame points -> NED with the vehicle at ``position`` and heading r(ψ, θ)."""
    p = np.asarray(points_body, dtype=np.float64).reshape(-1, 3)
    return p @ rot_yaw_pitch(yaw, pitch).T + np.asarray(position, dtype=np.float64)


def decode_packet(data: bytes) -> Any:
    """One RIP1/RIP2 packet -> its message (RangeImage, BitmapImageGreyscale8, ImuBatch)."""
    rip = _protocol()
    try:
        return rip.unpackb(data)
    except ValueError as exc:
        raise RangeImageError(f"bad Range Image Protocol packet: {exc}") from exc


def read_range_images(stream: BinaryIO) -> Iterator[Any]:
    """The RangeImages of a stream of back-to-back packets (a recorded file); other
    messages, and undocumented types the sonar may send, are skipped."""
    rip = _protocol()
    while True:
        try:
            msg = rip.unpack(stream, max_packet_size=2**31)
        except EOFError:
            return
        except rip.UnknownProtobufTypeError:
            continue
        except ValueError as exc:
            raise RangeImageError(f"bad Range Image Protocol packet: {exc}") from exc
        if isinstance(msg, rip.RangeImage):
            yield msg
