"""Headless point-splatting renderer: solid samples and fluid particles to an RGB image, CPU or CUDA.

Three passes of Botsch et al. 2005 (visibility with a depth offset ε, blending of the attributes of the
fragments within ε of the front, deferred Phong shading); the kernels and their formulas are in
:mod:`warp_erosion.kernels.splat`. Everything here is host side: the camera, lights and settings as
dataclasses, array conversion, buffer reuse, and image output (PNG, GIF, notebook display).

Importing this module compiles and launches nothing; the splat kernels are built on the first frame
with at least one splat (a frame with none returns the background without touching the device).

Typical use::

    radii = estimate_splat_radii(points)
    camera = Camera.framing(points, direction=(0.3, 0.2, 1.0), width=640, height=480)
    image = render_splats(points, normals, radii, color_by(speed, "water"), camera)
    save_png("frame.png", image)
"""

from __future__ import annotations

import difflib
import io
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import warp as wp

from warp_erosion.kernels import phase as _phase
from warp_erosion.kernels import splat as _splat

__all__ = [
    "Camera",
    "Image",
    "Light",
    "RenderSettings",
    "SplatRenderer",
    "color_by",
    "coverage_metrics",
    "default_lights",
    "estimate_fluid_normals",
    "fluid_surface_splats",
    "estimate_splat_radii",
    "raycast_mesh",
    "render_splats",
    "render_splats_with_weights",
    "save_animation",
    "save_png",
]

Vec3 = tuple[float, float, float]


# --------------------------------------------------------------------------------------------------
# Camera, lights, settings
# --------------------------------------------------------------------------------------------------


def _unit(v: Any, name: str) -> np.ndarray:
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
        forward = _unit(np.subtract(self.target, self.eye), "Camera target - eye")
        right = np.cross(forward, _unit(self.up, "Camera.up"))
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
        eye = centre + _unit(direction, "direction") * margin * radius / math.sin(half)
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


# --------------------------------------------------------------------------------------------------
# Array conversion
# --------------------------------------------------------------------------------------------------


def _device_array(values: Any, dtype: Any, device: wp.Device, name: str, count: int | None = None):
    """``values`` as a Warp array of ``dtype`` on ``device`` (no copy if it already is one)."""
    if isinstance(values, wp.array):
        if values.dtype != dtype:
            raise TypeError(f"{name} is a wp.array of {values.dtype.__name__}, expected {dtype.__name__}")
        out = values if values.device == device else values.to(device)
    else:
        np_dtype = {wp.vec3: np.float32, wp.float32: np.float32, wp.uint8: np.uint8, wp.int32: np.int32}[
            dtype
        ]
        arr = np.ascontiguousarray(values, dtype=np_dtype)
        if dtype == wp.vec3:
            if arr.ndim != 2 or arr.shape[1] != 3:
                raise ValueError(f"{name} must have shape (N, 3), got {arr.shape}")
        elif arr.ndim != 1:
            raise ValueError(f"{name} must have shape (N,), got {arr.shape}")
        out = wp.array(arr, dtype=dtype, device=device)
    if count is not None and out.shape[0] != count:
        raise ValueError(f"{name} has {out.shape[0]} entries, expected {count} (one per splat)")
    return out


def _per_splat(values: Any, count: int, width: int, default: Any, name: str) -> Any:
    """Broadcast a single value (or None → ``default``) to one per splat; arrays pass through."""
    if values is None:
        values = default
    if isinstance(values, wp.array):
        return values
    arr = np.asarray(values, dtype=np.float32)
    single = arr.ndim == 0 if width == 1 else arr.shape == (width,)
    if single:
        return np.broadcast_to(arr, (count,) if width == 1 else (count, width))
    return arr


def _count(positions: Any) -> int:
    if isinstance(positions, wp.array):
        return positions.shape[0]
    arr = np.asarray(positions)
    if arr.size == 0:
        return 0
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"positions must have shape (N, 3), got {arr.shape}")
    return arr.shape[0]


# --------------------------------------------------------------------------------------------------
# Renderer
# --------------------------------------------------------------------------------------------------


DEFAULT_SPLAT_COLOR: Vec3 = (0.78, 0.75, 0.7)
"""Albedo of splats rendered without colours."""


class SplatRenderer:
    """Renders splat frames on one device, keeping its frame buffers between frames of one size.

    Use it directly for animations and benchmarks (it returns device arrays, no copy back);
    :func:`render_splats` is the one-call form.
    """

    def __init__(self, device: wp.DeviceLike = None) -> None:
        self.device = wp.get_device(device)
        self._size: tuple[int, int] | None = None

    def _buffers(self, width: int, height: int) -> None:
        if self._size == (width, height):
            return
        pixels = width * height
        self.depth = wp.empty(pixels, dtype=wp.float32, device=self.device)
        """Front depth + ε per pixel [m], pass 1."""
        self.accum = wp.empty((pixels, _splat.ACCUM_CHANNELS), dtype=wp.int32, device=self.device)
        """Fixed-point Σw·colour, Σw·normal, Σw per pixel, pass 2."""
        self.image = wp.empty((height, width), dtype=wp.vec3, device=self.device)
        """Shaded linear RGB in [0, 1], shape [height, width], pass 3."""
        self.weight = wp.empty((height, width), dtype=wp.float32, device=self.device)
        """Σw per pixel (0 where no splat reached), shape [height, width]."""
        self._size = (width, height)

    def render(
        self,
        positions: Any,
        normals: Any,
        radii: Any,
        colors: Any,
        camera: Camera,
        lights: Sequence[Light] | None = None,
        facing: Any = None,
        settings: RenderSettings | None = None,
    ) -> tuple[wp.array, wp.array]:
        """Render one frame; returns the device arrays (image [H, W] vec3, weight [H, W] float).

        Arguments are as for :func:`render_splats`. The returned arrays are reused by the next call.
        """
        settings = settings or RenderSettings()
        lights = default_lights(camera) if lights is None else list(lights)
        width, height = camera.width, camera.height
        self._buffers(width, height)
        count = _count(positions)
        if count == 0:
            # Nothing to draw: fill on the host side of Warp, so no splat kernel is built or launched.
            self.image.fill_(wp.vec3(*settings.background))
            self.weight.zero_()
            return self.image, self.weight

        dev = self.device
        pos = _device_array(positions, wp.vec3, dev, "positions")
        if normals is None:
            nrm = wp.zeros(count, dtype=wp.vec3, device=dev)
            facing = np.ones(count, dtype=np.uint8) if facing is None else facing
        else:
            nrm = _device_array(normals, wp.vec3, dev, "normals", count)
        if radii is None:
            radii = estimate_splat_radii(pos)
        rad = _device_array(_per_splat(radii, count, 1, None, "radii"), wp.float32, dev, "radii", count)
        col = _device_array(
            _per_splat(colors, count, 3, DEFAULT_SPLAT_COLOR, "colors"), wp.vec3, dev, "colors", count
        )
        if facing is None:
            fac = wp.zeros(count, dtype=wp.uint8, device=dev)
        elif isinstance(facing, wp.array):
            fac = _device_array(facing, wp.uint8, dev, "facing", count)
        else:
            fac = _device_array(np.asarray(facing).astype(np.uint8), wp.uint8, dev, "facing", count)

        if lights:
            dirs = np.stack([_unit(light.direction, "Light.direction") for light in lights])
            radiance = np.stack(
                [float(light.intensity) * np.asarray(light.color, np.float64) for light in lights]
            )
        else:
            dirs, radiance = np.zeros((0, 3)), np.zeros((0, 3))
        light_dirs = wp.array(dirs.astype(np.float32), dtype=wp.vec3, device=dev)
        light_rad = wp.array(radiance.astype(np.float32), dtype=wp.vec3, device=dev)

        view = _pinhole_view(camera)
        culling = int(bool(settings.backface_culling))

        self.depth.fill_(float("inf"))
        self.accum.zero_()
        wp.launch(
            _splat.splat_visibility,
            dim=count,
            inputs=[pos, nrm, rad, fac, view, float(settings.depth_epsilon), culling],
            outputs=[self.depth],
            device=dev,
        )
        wp.launch(
            _splat.splat_accumulate,
            dim=count,
            inputs=[pos, nrm, rad, fac, col, view, float(settings.falloff), culling, self.depth],
            outputs=[self.accum],
            device=dev,
        )
        wp.launch(
            _splat.splat_shade,
            dim=(height, width),
            inputs=[
                self.accum,
                view,
                light_dirs,
                light_rad,
                float(settings.ambient),
                float(settings.specular),
                float(settings.shininess),
                wp.vec3(*settings.background),
            ],
            outputs=[self.image, self.weight],
            device=dev,
        )
        return self.image, self.weight


def render_splats_with_weights(
    positions: Any,
    normals: Any,
    radii: Any,
    colors: Any,
    camera: Camera,
    lights: Sequence[Light] | None = None,
    device: wp.DeviceLike = None,
    facing: Any = None,
    settings: RenderSettings | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """As :func:`render_splats`, also returning the blend weight Σw per pixel, shape (H, W) float32.

    Σw = 0 marks a pixel no splat covers: inside an object's silhouette that is a hole.
    """
    settings = settings or RenderSettings()
    if _count(positions) == 0:
        image = np.empty((camera.height, camera.width, 3), dtype=np.float32)
        image[:] = np.asarray(settings.background, dtype=np.float32)
        return image, np.zeros((camera.height, camera.width), dtype=np.float32)
    image, weight = SplatRenderer(device).render(
        positions, normals, radii, colors, camera, lights=lights, facing=facing, settings=settings
    )
    return image.numpy().astype(np.float32, copy=False), weight.numpy()


def render_splats(
    positions: Any,
    normals: Any,
    radii: Any,
    colors: Any,
    camera: Camera,
    lights: Sequence[Light] | None = None,
    device: wp.DeviceLike = None,
    facing: Any = None,
    settings: RenderSettings | None = None,
) -> np.ndarray:
    """Render splats to an image, shape (H, W, 3) float32 linear RGB in [0, 1].

    Args:
        positions: splat centres [m], shape (N, 3) (numpy or a ``wp.array`` of vec3).
        normals: unit surface normals, shape (N, 3), or None (every splat drawn as a facing sphere).
        radii: splat radii [m], shape (N,) or one value; None → :func:`estimate_splat_radii`.
        colors: albedo, shape (N, 3), one RGB triple, or None (:data:`DEFAULT_SPLAT_COLOR`).
        camera: the view and image size.
        lights: directional lights; None → :func:`default_lights` of the camera; [] → ambient only.
        device: Warp device, e.g. "cpu" or "cuda:0"; None → Warp's default device.
        facing: per-splat flag, shape (N,): draw as a camera-facing disc shaded like a sphere
            (interior fluid particles, see :func:`estimate_fluid_normals`); None → none.
        settings: material, blending and background.
    """
    return render_splats_with_weights(
        positions, normals, radii, colors, camera, lights, device, facing, settings
    )[0]


# --------------------------------------------------------------------------------------------------
# Splat attributes from the point cloud
# --------------------------------------------------------------------------------------------------


def _pinhole_view(camera: Camera) -> _splat.PinholeView:
    """``camera`` as the splat kernels take it (float32, world space)."""
    view = _splat.PinholeView()
    view.right, view.up, view.forward = (wp.vec3(*v.astype(np.float32)) for v in camera.basis())
    view.eye = wp.vec3(*np.asarray(camera.eye, dtype=np.float32))
    view.focal = float(camera.focal_px)
    view.width, view.height = int(camera.width), int(camera.height)
    view.near = float(camera.near)
    return view


def _hash_grid(points: wp.array, cell: float, device: wp.Device) -> wp.HashGrid:
    grid = wp.HashGrid(128, 128, 128, device=device)
    grid.build(points, cell)
    return grid


def estimate_splat_radii(
    positions: Any,
    k: int = 8,
    scale: float = 1.5,
    device: wp.DeviceLike = None,
    max_rounds: int = 8,
) -> np.ndarray:
    """Splat radius per sample [m] = ``scale`` × mean distance to its ``k`` nearest samples.

    With N random samples on an area A the mean spacing is about sqrt(A/N); radii near 1.5× that
    leave ~0.1% holes (PHYSICS.md §7), and the k-nearest mean (≈ 1.1 sqrt(A/N) for k = 8) adapts
    the radius to clumps and gaps. The search starts at twice the spacing the bounding box suggests
    and doubles, for the samples that found fewer than k, up to ``max_rounds`` times.

    Returns a float32 array of shape (N,); a ``wp.array`` input gives a ``wp.array`` on its device.
    """
    if not 1 <= int(k) <= int(_splat.KNN_MAX):
        raise ValueError(f"k must be between 1 and {int(_splat.KNN_MAX)}, got {k}")
    k = int(k)
    as_warp = isinstance(positions, wp.array)
    dev = positions.device if as_warp and device is None else wp.get_device(device)
    count = _count(positions)
    if count == 0:
        return wp.zeros(0, dtype=wp.float32, device=dev) if as_warp else np.zeros(0, np.float32)
    pos = _device_array(positions, wp.vec3, dev, "positions")
    host = pos.numpy()
    extent = np.maximum(host.max(axis=0) - host.min(axis=0), 0.0)
    diagonal = max(float(np.linalg.norm(extent)), 1.0e-6)
    area = 2.0 * (extent[0] * extent[1] + extent[1] * extent[2] + extent[2] * extent[0])
    search = max(2.0 * math.sqrt(area / count) * math.sqrt(k / 8.0), 1.0e-4 * diagonal)

    counts = wp.zeros(count, dtype=wp.int32, device=dev)
    radii = wp.zeros(count, dtype=wp.float32, device=dev)
    wanted = min(k, count - 1)
    for _ in range(max_rounds):
        grid = _hash_grid(pos, search, dev)
        wp.launch(
            _splat.splat_radius_knn,
            dim=count,
            inputs=[grid.id, pos, search, k, float(scale)],
            outputs=[counts, radii],
            device=dev,
        )
        if wanted == 0 or counts.numpy().min() >= wanted or search > 2.0 * diagonal:
            break
        search *= 2.0
    out = radii.numpy()
    lonely = out <= 0.0
    if lonely.any():
        # Samples with no neighbour at all (a single point): borrow the typical radius.
        out[lonely] = float(np.median(out[~lonely])) if (~lonely).any() else 0.01 * diagonal
    return wp.array(out, dtype=wp.float32, device=dev) if as_warp else out


def _fluid_arrays(positions: Any, phase: Any, volumes: Any, h: float, count: int, dev: wp.Device):
    """Device positions, volumes (default (h/2)³) and phases (default all fluid) of a particle
    set, with a hash grid of cell h over it: the inputs of the colour-field kernels."""
    pos = _device_array(positions, wp.vec3, dev, "positions")
    phases = np.full(count, int(_phase.FLUID), np.int32) if phase is None else np.asarray(phase, np.int32)
    vol = _per_splat((0.5 * h) ** 3 if volumes is None else volumes, count, 1, None, "volumes")
    return (
        pos,
        _device_array(vol, wp.float32, dev, "volumes", count),
        _device_array(phases, wp.int32, dev, "phase", count),
        _hash_grid(pos, h, dev),
    )


def estimate_fluid_normals(
    positions: Any,
    smoothing_length: float,
    phase: Any = None,
    volumes: Any = None,
    surface_threshold: float = 0.1,
    device: wp.DeviceLike = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Outward normals of fluid particles from the colour-field gradient (Müller et al. 2003, §5).

    Args:
        positions: particle positions [m], shape (N, 3).
        smoothing_length: kernel support h [m] of the poly6 colour field.
        phase: particle phase, shape (N,) (:data:`~warp_erosion.kernels.phase.FLUID` etc.);
            None → all fluid. Only fluid particles get a normal, and only fluid neighbours count.
        volumes: particle volumes m/ρ [m³], shape (N,) or one value; None → (h/2)³, the volume of a
            particle on a lattice of spacing h/2.
        surface_threshold: |∇c|·h below which a particle is interior (no normal, drawn facing).

    Returns:
        ``(normals, facing)``: unit normals, shape (N, 3) float32 (zero for interior and non-fluid
        particles), and the facing flag, shape (N,) bool (interior fluid particles).
    """
    h = float(smoothing_length)
    if not h > 0.0:
        raise ValueError(f"smoothing_length must be > 0, got {smoothing_length}")
    dev = wp.get_device(device)
    count = _count(positions)
    if count == 0:
        return np.zeros((0, 3), np.float32), np.zeros(0, bool)
    pos, vol, phases, grid = _fluid_arrays(positions, phase, volumes, h, count, dev)
    normals = wp.zeros(count, dtype=wp.vec3, device=dev)
    facing = wp.zeros(count, dtype=wp.uint8, device=dev)
    wp.launch(
        _splat.color_field_normals,
        dim=count,
        inputs=[
            grid.id,
            pos,
            vol,
            phases,
            h,
            float(surface_threshold),
        ],
        outputs=[normals, facing],
        device=dev,
    )
    return normals.numpy(), facing.numpy().astype(bool)


def fluid_surface_splats(
    positions: Any,
    normals: Any,
    smoothing_length: float,
    spacing: float,
    phase: Any = None,
    volumes: Any = None,
    per_particle: int = 4,
    iso: float = 0.5,
    device: wp.DeviceLike = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Extra splats on the fluid's colour-field iso-surface, for rendering only.

    For every fluid particle with a surface normal (from :func:`estimate_fluid_normals`),
    ``per_particle`` points on a ring of radius spacing/2 around it are projected onto the
    iso-surface c = ``iso`` (half the interior value of the colour field), so a coarse fluid
    renders as a closed surface. Inputs are copied; nothing goes back to the simulation.

    Returns:
        ``(points, normals, source)``: shape (M, 3) float32 each, M ≤ per_particle × surface
        particles, and the index of the particle each extra splat was made from (shape (M,)),
        to colour it like its particle.
    """
    if int(per_particle) < 1:
        raise ValueError(f"per_particle must be ≥ 1, got {per_particle!r}")
    h = float(smoothing_length)
    dev = wp.get_device(device)
    count = _count(positions)
    if count == 0:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32), np.zeros(0, np.int64)
    pos, vol, phases, grid = _fluid_arrays(positions, phase, volumes, h, count, dev)
    nrm = _device_array(normals, wp.vec3, dev, "normals")
    total = count * int(per_particle)
    out_p = wp.zeros(total, dtype=wp.vec3, device=dev)
    out_n = wp.zeros(total, dtype=wp.vec3, device=dev)
    valid = wp.zeros(total, dtype=wp.uint8, device=dev)
    wp.launch(
        _splat.surface_splats,
        dim=total,
        inputs=[
            grid.id,
            pos,
            vol,
            phases,
            nrm,
            h,
            0.5 * float(spacing),
            float(iso),
            int(per_particle),
        ],
        outputs=[out_p, out_n, valid],
        device=dev,
    )
    keep = valid.numpy().astype(bool)
    source = np.nonzero(keep)[0] // int(per_particle)
    return out_p.numpy()[keep], out_n.numpy()[keep], source


# --------------------------------------------------------------------------------------------------
# Reference ray cast and coverage metrics
# --------------------------------------------------------------------------------------------------


def raycast_mesh(
    vertices: Any, faces: Any, camera: Camera, device: wp.DeviceLike = None
) -> tuple[np.ndarray, np.ndarray]:
    """Ray-cast a triangle mesh through the renderer's pixel rays (``wp.mesh_query_ray``).

    Returns ``(silhouette, depth)``: bool (H, W) hit mask and view depth [m] (0 where missed). It is
    the reference for :func:`coverage_metrics`.
    """
    dev = wp.get_device(device)
    mesh = wp.Mesh(
        points=wp.array(np.asarray(vertices, np.float32).reshape(-1, 3), dtype=wp.vec3, device=dev),
        indices=wp.array(np.asarray(faces, np.int32).reshape(-1), dtype=wp.int32, device=dev),
    )
    hit = wp.zeros((camera.height, camera.width), dtype=wp.int32, device=dev)
    depth = wp.zeros((camera.height, camera.width), dtype=wp.float32, device=dev)
    wp.launch(
        _splat.raycast_mesh_depth,
        dim=(camera.height, camera.width),
        inputs=[mesh.id, _pinhole_view(camera)],
        outputs=[hit, depth],
        device=dev,
    )
    return hit.numpy().astype(bool), depth.numpy()


def coverage_metrics(weights: np.ndarray, silhouette: np.ndarray) -> dict[str, float]:
    """Hole ratio and silhouette IoU of a splat frame against a reference silhouette.

    ``hole_ratio``: pixels inside ``silhouette`` with Σw = 0, over the silhouette's pixels.
    ``iou``: |covered ∩ silhouette| / |covered ∪ silhouette| with covered = Σw > 0.
    """
    covered = np.asarray(weights) > 0.0
    silhouette = np.asarray(silhouette, dtype=bool)
    if covered.shape != silhouette.shape:
        raise ValueError(f"weights {covered.shape} and silhouette {silhouette.shape} differ in shape")
    inside = int(silhouette.sum())
    union = int((covered | silhouette).sum())
    return {
        "hole_ratio": float((silhouette & ~covered).sum() / inside) if inside else 0.0,
        "iou": float((covered & silhouette).sum() / union) if union else 1.0,
        "silhouette_pixels": float(inside),
    }


# --------------------------------------------------------------------------------------------------
# Colour maps
# --------------------------------------------------------------------------------------------------


def _hex(code: str) -> tuple[float, float, float]:
    return tuple(int(code[i : i + 2], 16) / 255.0 for i in (1, 3, 5))


_COLORMAPS: dict[str, np.ndarray] = {
    # Piecewise-linear through the 5-class viridis palette.
    "viridis": np.array([_hex(c) for c in ("#440154", "#3b528b", "#21918c", "#5ec962", "#fde725")]),
    # Diverging, for signed fields (pressure, density error): blue, grey, red.
    "coolwarm": np.array([(0.23, 0.3, 0.75), (0.87, 0.87, 0.87), (0.71, 0.02, 0.15)]),
    # Fluid speed: deep water to foam.
    "water": np.array([(0.04, 0.16, 0.4), (0.16, 0.48, 0.8), (0.6, 0.86, 1.0), (1.0, 1.0, 1.0)]),
    "gray": np.array([(0.0, 0.0, 0.0), (1.0, 1.0, 1.0)]),
    # Erosion of a solid sample: intact sandstone to rust as its material goes.
    "erosion": np.array([(0.8, 0.7, 0.55), (0.85, 0.45, 0.2), (0.6, 0.1, 0.05)]),
}

PHASE_COLORS: dict[int, Vec3] = {
    int(_phase.FLUID): (0.22, 0.5, 0.85),
    int(_phase.SOLID): (0.8, 0.7, 0.55),
    int(_phase.INACTIVE): (0.45, 0.45, 0.45),
}
"""Albedo per particle phase for ``color_by(phase, "phase")``: water blue, sandstone, grey."""


def color_by(
    values: Any, cmap: str = "viridis", vmin: float | None = None, vmax: float | None = None
) -> np.ndarray:
    """Per-particle colours, shape (N, 3) float32, from a scalar per particle.

    ``cmap`` is one of "viridis" (density), "water" (speed), "coolwarm" (signed fields), "erosion"
    (the eroded fraction of solid samples), "gray", or
    "phase" (categorical, :data:`PHASE_COLORS`). Continuous maps stretch [vmin, vmax] (default: the
    data's range) over the map; NaN values are grey.
    """
    values = np.asarray(values.numpy() if isinstance(values, wp.array) else values).reshape(-1)
    if cmap == "phase":
        out = np.empty((len(values), 3), np.float32)
        out[:] = PHASE_COLORS[int(_phase.INACTIVE)]
        for code, rgb in PHASE_COLORS.items():
            out[values == code] = rgb
        return out
    if cmap not in _COLORMAPS:
        names = [*_COLORMAPS, "phase"]
        close = difflib.get_close_matches(cmap, names, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ValueError(f"unknown colour map {cmap!r}, expected one of {names}{hint}")
    values = values.astype(np.float64)
    finite = np.isfinite(values)
    lo = vmin if vmin is not None else (float(values[finite].min()) if finite.any() else 0.0)
    hi = vmax if vmax is not None else (float(values[finite].max()) if finite.any() else 1.0)
    t = np.clip((values - lo) / (hi - lo), 0.0, 1.0) if hi > lo else np.zeros_like(values)
    anchors = _COLORMAPS[cmap]
    x = np.linspace(0.0, 1.0, len(anchors))
    out = np.stack([np.interp(np.nan_to_num(t), x, anchors[:, c]) for c in range(3)], axis=1)
    out[~finite] = 0.5
    return out.astype(np.float32)


# --------------------------------------------------------------------------------------------------
# Images and files
# --------------------------------------------------------------------------------------------------


def _to_uint8(image: Any) -> np.ndarray:
    if isinstance(image, Image):
        image = image.pixels
    elif isinstance(image, wp.array):
        image = image.numpy()
    arr = np.asarray(image)
    if arr.dtype != np.uint8:
        arr = (np.clip(np.nan_to_num(arr.astype(np.float32)), 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
    if arr.ndim not in (2, 3) or (arr.ndim == 3 and arr.shape[2] not in (3, 4)):
        raise ValueError(f"an image must have shape (H, W), (H, W, 3) or (H, W, 4), got {arr.shape}")
    return arr


@dataclass
class Image:
    """A rendered frame that shows itself in a notebook (``_repr_png_``) and saves as PNG."""

    pixels: np.ndarray = field(repr=False)
    """Linear RGB in [0, 1], shape (H, W, 3) float32 (or uint8)."""

    @property
    def width(self) -> int:
        return int(self.pixels.shape[1])

    @property
    def height(self) -> int:
        return int(self.pixels.shape[0])

    def to_uint8(self) -> np.ndarray:
        """8-bit RGB, shape (H, W, 3)."""
        return _to_uint8(self.pixels)

    def to_png(self) -> bytes:
        """The frame encoded as PNG."""
        from PIL import Image as _PILImage

        buffer = io.BytesIO()
        _PILImage.fromarray(self.to_uint8()).save(buffer, format="PNG")
        return buffer.getvalue()

    def _repr_png_(self) -> bytes:
        return self.to_png()

    def save(self, path: str | Path) -> Path:
        """Write the frame as PNG; returns the path."""
        return save_png(path, self.pixels)

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        return np.asarray(self.pixels, dtype=dtype)

    def __repr__(self) -> str:
        return f"Image({self.width}×{self.height})"


def save_png(path: str | Path, image: Any) -> Path:
    """Write an image (float in [0, 1] or uint8; (H, W), (H, W, 3) or (H, W, 4)) as PNG via Pillow."""
    from PIL import Image as _PILImage

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _PILImage.fromarray(_to_uint8(image)).save(path, format="PNG")
    return path


def save_animation(path: str | Path, frames: Iterable[Any], fps: float = 24.0) -> Path:
    """Write frames as an animated GIF (Pillow) or, when imageio is installed, an MP4.

    The format follows the suffix: ``.gif`` always works; ``.mp4`` needs ``imageio`` with an ffmpeg
    plugin (not a dependency of warp_erosion).
    """
    path = Path(path)
    images = [_to_uint8(frame) for frame in frames]
    if not images:
        raise ValueError("save_animation needs at least one frame")
    path.parent.mkdir(parents=True, exist_ok=True)
    suffix = path.suffix.lower()
    if suffix == ".gif":
        from PIL import Image as _PILImage

        pil = [_PILImage.fromarray(img) for img in images]
        pil[0].save(path, save_all=True, append_images=pil[1:], duration=max(1, round(1000.0 / fps)), loop=0)
    elif suffix == ".mp4":
        try:
            import imageio.v2 as imageio
        except ImportError as err:
            raise RuntimeError(
                f"writing {path.name} needs imageio with ffmpeg (pip install imageio[ffmpeg]); "
                "or save a .gif, which needs only Pillow"
            ) from err
        imageio.mimwrite(path, images, fps=fps)
    else:
        raise ValueError(f"save_animation writes .gif or .mp4, got {path.name!r}")
    return path
