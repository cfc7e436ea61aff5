"""The view of a splat frame: a pinhole camera, directional lights and the material settings.

Host-side dataclasses only; :func:`pinhole_view` turns a :class:`Camera` into the struct the splat
kernels take (``kernels/splat.py``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import warp as wp

from warp_erosion.kernels import splat as _splat

Vec3 = tuple[float, float, float]


def unit_vector(v: Any, name: str) -> np.ndarray:
    """``v`` normalised, float64; a zero or non-finite vector is a ``ValueError`` naming ``name``,
    since a camera or light built from one would render NaN silently."""
    v = np.asarray(v, dtype=np.float64).reshape(3)
    length = float(np.linalg.norm(v))
    if not np.isfinite(length) or length == 0.0:
        raise ValueError(f"{name} must be a finite non-zero 3-vector, got {tuple(v)}")
    return v / length


@dataclass
class Camera:
    """A pinhole camera looking from ``eye`` at ``target``; pixels are square, row 0 is the top."""

    eye: Vec3 = (0.0, 0.0, 3.0)
    """Eye position [m], world space."""
    target: Vec3 = (0.0, 0.0, 0.0)
    """Point the camera looks at [m], world space."""
    up: Vec3 = (0.0, 1.0, 0.0)
    """World direction that appears upwards in the image (need not be orthogonal to the view)."""
    fov_y: float = 40.0
    """Vertical field of view [degrees]."""
    width: int = 640
    """Image width [pixels]."""
    height: int = 480
    """Image height [pixels]."""
    near: float = 1.0e-3
    """Near clipping distance [m]: splats whose bounding sphere reaches closer are skipped."""

    def __post_init__(self) -> None:
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise ValueError(f"Camera width and height must be positive, got {self.width}×{self.height}")
        if not 0.0 < float(self.fov_y) < 180.0:
            raise ValueError(f"Camera.fov_y is in degrees and must lie in (0, 180), got {self.fov_y}")
        self.width, self.height = int(self.width), int(self.height)

    def basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Orthonormal (right, up, forward) of the view, world space; forward points at the target."""
        forward = unit_vector(np.subtract(self.target, self.eye), "Camera target - eye")
        right = np.cross(forward, unit_vector(self.up, "Camera.up"))
        if np.linalg.norm(right) < 1.0e-9:
            raise ValueError(
                f"Camera.up {tuple(self.up)} is parallel to the view direction {tuple(forward)}; "
                "pick another up"
            )
        right /= np.linalg.norm(right)
        return right, np.cross(right, forward), forward

    def look_at(self) -> np.ndarray:
        """World-to-camera 4×4 matrix (OpenGL convention: camera at the origin looking down -z)."""
        right, up, forward = self.basis()
        view = np.eye(4)
        view[0, :3], view[1, :3], view[2, :3] = right, up, -forward
        view[:3, 3] = -view[:3, :3] @ np.asarray(self.eye, dtype=np.float64)
        return view

    @property
    def focal_px(self) -> float:
        """Focal length [pixels]: half the image height over tan(fov_y / 2)."""
        return 0.5 * self.height / math.tan(math.radians(0.5 * self.fov_y))

    @classmethod
    def framing(
        cls,
        points: Any,
        direction: Sequence[float] = (0.0, 0.0, 1.0),
        up: Sequence[float] = (0.0, 1.0, 0.0),
        fov_y: float = 30.0,
        width: int = 640,
        height: int = 480,
        margin: float = 1.1,
    ) -> Camera:
        """A camera on the side ``direction`` (from the points towards the eye) that fits their
        bounding sphere, times ``margin``, into the narrower of the two fields of view."""
        pts = np.asarray(points.numpy() if isinstance(points, wp.array) else points, dtype=np.float64)
        pts = pts.reshape(-1, 3)
        if len(pts) == 0:
            raise ValueError("Camera.framing needs at least one point")
        centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
        radius = max(float(np.sqrt(((pts - centre) ** 2).sum(axis=1).max())), 1.0e-6)
        half_y = math.radians(0.5 * fov_y)
        half = min(half_y, math.atan(math.tan(half_y) * width / height))
        eye = centre + unit_vector(direction, "direction") * margin * radius / math.sin(half)
        return cls(tuple(eye), tuple(centre), tuple(float(u) for u in up), fov_y, width, height)


@dataclass
class Light:
    """A directional light."""

    direction: Vec3 = (0.3, 0.6, 1.0)
    """Direction from the surface towards the light (world space; normalised on use)."""
    color: Vec3 = (1.0, 1.0, 1.0)
    """Linear RGB colour of the light."""
    intensity: float = 1.0
    """Scale on ``color``; the radiance is ``intensity * color``."""


def default_lights(camera: Camera) -> list[Light]:
    """A key light above-left of the camera and a dim fill from the right, fixed to the view."""
    right, up, forward = camera.basis()
    key = -0.45 * right + 0.6 * up - 0.65 * forward
    fill = 0.7 * right + 0.1 * up - 0.5 * forward
    return [
        Light(tuple(key / np.linalg.norm(key)), (1.0, 0.98, 0.94), 0.85),
        Light(tuple(fill / np.linalg.norm(fill)), (0.85, 0.9, 1.0), 0.3),
    ]


@dataclass
class RenderSettings:
    """Material, blending and background of a splat frame."""

    background: Vec3 = (0.1, 0.11, 0.13)
    """Linear RGB of pixels that no splat covers."""
    ambient: float = 0.12
    """Ambient term k_a: the fraction of the albedo shown without any light."""
    specular: float = 0.3
    """Specular term k_s of the Phong model (white highlights)."""
    shininess: float = 40.0
    """Phong exponent of the highlight."""
    depth_epsilon: float = 1.0
    """Visibility offset ε in splat radii: fragments within ε·r behind the front surface are blended."""
    falloff: float = 2.0
    """Blend weight exp(-falloff ρ²) at ρ radii from a splat's centre (exp(-2) ≈ 0.14 at the rim)."""
    backface_culling: bool = True
    """Skip oriented splats whose normal faces away from the eye (facing splats are never culled)."""

    def __post_init__(self) -> None:
        for name in ("ambient", "specular", "shininess", "depth_epsilon", "falloff"):
            if not float(getattr(self, name)) >= 0.0:
                raise ValueError(f"RenderSettings.{name} must be >= 0, got {getattr(self, name)}")


def pinhole_view(camera: Camera) -> _splat.PinholeView:
    """``camera`` as the splat kernels take it (float32, world space)."""
    view = _splat.PinholeView()
    view.right, view.up, view.forward = (wp.vec3(*v.astype(np.float32)) for v in camera.basis())
    view.eye = wp.vec3(*np.asarray(camera.eye, dtype=np.float32))
    view.focal = float(camera.focal_px)
    view.width, view.height = int(camera.width), int(camera.height)
    view.near = float(camera.near)
    return view
