"""The splat renderer: three passes of Botsch et al. 2005 (docs/physics.md §14) over a frame's
splats, and the splat radii from the point cloud's spacing."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import warp as wp

from warp_erosion.kernels import splat as _splat

from .arrays import device_array, hash_grid, per_splat, splat_count
from .camera import Camera, Light, RenderSettings, Vec3, default_lights, pinhole_view, unit_vector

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
        count = splat_count(positions)
        if count == 0:
            # Nothing to draw: fill on the host side of Warp, so no splat kernel is built or launched.
            self.image.fill_(wp.vec3(*settings.background))
            self.weight.zero_()
            return self.image, self.weight

        dev = self.device
        pos = device_array(positions, wp.vec3, dev, "positions")
        if normals is None:
            nrm = wp.zeros(count, dtype=wp.vec3, device=dev)
            facing = np.ones(count, dtype=np.uint8) if facing is None else facing
        else:
            nrm = device_array(normals, wp.vec3, dev, "normals", count)
        if radii is None:
            radii = estimate_splat_radii(pos)
        rad = device_array(per_splat(radii, count, 1, None, "radii"), wp.float32, dev, "radii", count)
        col = device_array(
            per_splat(colors, count, 3, DEFAULT_SPLAT_COLOR, "colors"), wp.vec3, dev, "colors", count
        )
        if facing is None:
            fac = wp.zeros(count, dtype=wp.uint8, device=dev)
        elif isinstance(facing, wp.array):
            fac = device_array(facing, wp.uint8, dev, "facing", count)
        else:
            fac = device_array(np.asarray(facing).astype(np.uint8), wp.uint8, dev, "facing", count)

        if lights:
            dirs = np.stack([unit_vector(light.direction, "Light.direction") for light in lights])
            radiance = np.stack(
                [float(light.intensity) * np.asarray(light.color, np.float64) for light in lights]
            )
        else:
            dirs, radiance = np.zeros((0, 3)), np.zeros((0, 3))
        light_dirs = wp.array(dirs.astype(np.float32), dtype=wp.vec3, device=dev)
        light_rad = wp.array(radiance.astype(np.float32), dtype=wp.vec3, device=dev)

        view = pinhole_view(camera)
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
    if splat_count(positions) == 0:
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


def estimate_splat_radii(
    positions: Any,
    k: int = 8,
    scale: float = 1.5,
    device: wp.DeviceLike = None,
    max_rounds: int = 8,
) -> np.ndarray:
    """Splat radius per sample [m] = ``scale`` × mean distance to its ``k`` nearest samples.

    With N random samples on an area A the mean spacing is about sqrt(A/N); radii near 1.5× that
    leave ~0.1% holes (docs/physics.md §14), and the k-nearest mean (≈ 1.1 sqrt(A/N) for k = 8) adapts
    the radius to clumps and gaps. The search starts at twice the spacing the bounding box suggests
    and doubles, for the samples that found fewer than k, up to ``max_rounds`` times.

    Returns a float32 array of shape (N,); a ``wp.array`` input gives a ``wp.array`` on its device.
    """
    if not 1 <= int(k) <= int(_splat.KNN_MAX):
        raise ValueError(f"k must be between 1 and {int(_splat.KNN_MAX)}, got {k}")
    k = int(k)
    as_warp = isinstance(positions, wp.array)
    dev = positions.device if as_warp and device is None else wp.get_device(device)
    count = splat_count(positions)
    if count == 0:
        return wp.zeros(0, dtype=wp.float32, device=dev) if as_warp else np.zeros(0, np.float32)
    pos = device_array(positions, wp.vec3, dev, "positions")
    host = pos.numpy()
    extent = np.maximum(host.max(axis=0) - host.min(axis=0), 0.0)
    diagonal = max(float(np.linalg.norm(extent)), 1.0e-6)
    area = 2.0 * (extent[0] * extent[1] + extent[1] * extent[2] + extent[2] * extent[0])
    search = max(2.0 * math.sqrt(area / count) * math.sqrt(k / 8.0), 1.0e-4 * diagonal)

    counts = wp.zeros(count, dtype=wp.int32, device=dev)
    radii = wp.zeros(count, dtype=wp.float32, device=dev)
    wanted = min(k, count - 1)
    for _ in range(max_rounds):
        grid = hash_grid(pos, search, dev)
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
