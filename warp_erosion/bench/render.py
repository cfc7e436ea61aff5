"""The ``render`` rows, the splat renderer: milliseconds per frame against splat count, per device.

The scene is a unit sphere of evenly spread splats (a Fibonacci lattice), normals outward, radius
1.5 × the mean spacing (overlapping discs, docs/physics.md §14), framed to fill the image height.
Two rows per size:

- ``splat_frame``: the three passes on device arrays (clear, visibility, blend, shade), synchronised;
- ``splat_frame+readback``: the same plus copying the RGB image back to a NumPy array.

Run ``python -m warp_erosion.bench.render [device ...]`` for a table (default: every device Warp sees).
Target on an H100: 10^6 splats in ≤ 5 ms at 1920×1080.
"""

from __future__ import annotations

import sys
import time

import numpy as np
import warp as wp

from warp_erosion.render import Camera, SplatRenderer, color_by

__all__ = ["bench_render", "fibonacci_sphere"]


def fibonacci_sphere(count: int) -> tuple[np.ndarray, np.ndarray]:
    """``count`` evenly spread points on the unit sphere and their (equal) outward normals."""
    k = np.arange(count, dtype=np.float64) + 0.5
    z = 1.0 - 2.0 * k / count
    ring = np.sqrt(np.maximum(1.0 - z * z, 0.0))
    azimuth = np.pi * (3.0 - np.sqrt(5.0)) * k
    points = np.stack([ring * np.cos(azimuth), ring * np.sin(azimuth), z], axis=1).astype(np.float32)
    return points, points.copy()


def bench_render(
    device: wp.DeviceLike,
    sizes: tuple[int, ...] = (10**5, 10**6),
    width: int = 1920,
    height: int = 1080,
    repeats: int = 3,
) -> list[dict]:
    """Time splat frames of a sphere of each size in ``sizes`` on ``device``.

    Returns rows ``{"name", "device", "splats", "ms_per_frame"}`` (median over ``repeats`` frames,
    after one untimed frame that builds the kernels).
    """
    dev = wp.get_device(device)
    renderer = SplatRenderer(dev)
    camera = Camera((0.25, 0.35, 3.6), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 36.0, width, height)
    rows = []
    for count in sizes:
        points, normals = fibonacci_sphere(int(count))
        radius = 1.5 * np.sqrt(4.0 * np.pi / count)
        arrays = (
            wp.array(points, dtype=wp.vec3, device=dev),
            wp.array(normals, dtype=wp.vec3, device=dev),
            wp.full(int(count), float(radius), dtype=wp.float32, device=dev),
            wp.array(color_by(points[:, 1], "viridis"), dtype=wp.vec3, device=dev),
        )

        def frame(readback: bool, arrays=arrays) -> None:
            image, _ = renderer.render(*arrays, camera)
            if readback:
                image.numpy()

        for name, readback in (("splat_frame", False), ("splat_frame+readback", True)):
            frame(readback)
            wp.synchronize_device(dev)
            times = []
            for _ in range(repeats):
                start = time.perf_counter()
                frame(readback)
                wp.synchronize_device(dev)
                times.append(1.0e3 * (time.perf_counter() - start))
            rows.append(
                {
                    "name": name,
                    "device": str(dev),
                    "splats": int(count),
                    "ms_per_frame": float(np.median(times)),
                    "resolution": f"{width}x{height}",
                }
            )
    return rows


def _print_table(rows: list[dict]) -> None:
    print(f"{'name':<22} {'device':<8} {'resolution':<10} {'splats':>9} {'ms/frame':>10}")
    for row in rows:
        print(
            f"{row['name']:<22} {row['device']:<8} {row['resolution']:<10} {row['splats']:>9} "
            f"{row['ms_per_frame']:>10.2f}"
        )


if __name__ == "__main__":
    wp.init()
    devices = sys.argv[1:] or [str(d) for d in wp.get_devices()]
    table = []
    for name in devices:
        table += bench_render(name)
    _print_table(table)
