"""The ``sampling`` rows, surface sampling: our Warp sampler against trimesh's on the Stanford bunny.

Run ``python -m warp_erosion.bench.sampling [device ...]`` for a table. Every timing is the median
of ``repeats`` runs after one warm-up, in one process, so the rows of one call compare directly.

Rows, per sample count:

- ``warp kernel``: :meth:`SurfaceSampler.sample` into preallocated arrays, timed from a
  ``wp.synchronize_device`` to the next. Excludes the one-time setup (face CDF and frames built and
  copied to the device, kernel compile/load), which is timed once in its own row.
- ``warp end-to-end``: :func:`sample_surface` with a prebuilt :class:`SurfaceSampler`: output
  allocation, kernel and the copy to NumPy. What a caller that wants NumPy arrays pays.
- ``trimesh``: ``trimesh.sample.sample_surface`` (points and face indices, float64, no normals).

``ratio_vs_trimesh`` is samples_per_s / trimesh's samples_per_s at the same count (> 1: faster).
"""

from __future__ import annotations

import statistics
import sys
import time

import numpy as np
import trimesh
import warp as wp

from warp_erosion.mesh import load_mesh
from warp_erosion.sampling import SurfaceSampler, sample_surface

__all__ = ["bench_sampling"]


def _median_seconds(run, repeats: int) -> float:
    run(0)  # warm-up: compile/load, first-touch of memory
    times = []
    for repeat in range(repeats):
        start = time.perf_counter()
        run(repeat + 1)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def bench_sampling(device: str, sizes=(10**4, 10**5, 10**6), repeats: int = 5) -> list[dict]:
    """Time surface sampling of the bunny on ``device`` next to trimesh's sampler.

    Returns one dict per row with keys ``name, device, samples, ms, samples_per_s,
    ratio_vs_trimesh``; the name says what the time includes.
    """
    device_name = str(wp.get_device(device))
    mesh = load_mesh("bunny")
    reference = mesh.to_trimesh()

    start = time.perf_counter()
    sampler = SurfaceSampler(mesh, device)
    sampler.sample(1, seed=0)
    wp.synchronize_device(sampler.device)
    setup_ms = 1e3 * (time.perf_counter() - start)

    rows = [
        {
            "name": "warp setup (CDF + frames to device, kernel compile or cache load), once per mesh",
            "device": device_name,
            "samples": 0,
            "ms": setup_ms,
            "samples_per_s": float("nan"),
            "ratio_vs_trimesh": float("nan"),
        }
    ]
    for count in sizes:
        out = sampler.allocate(count)

        def kernel(seed, out=out, count=count):
            wp.synchronize_device(sampler.device)
            sampler.sample(count, seed=seed, out=out)
            wp.synchronize_device(sampler.device)

        def end_to_end(seed, count=count):
            samples = sample_surface(sampler, count, seed=seed)
            return samples.points

        def with_trimesh(seed, count=count):
            points, faces = trimesh.sample.sample_surface(reference, count, seed=seed)
            return np.asarray(points)

        trimesh_s = _median_seconds(with_trimesh, repeats)
        for name, run in (
            ("warp kernel (preallocated output; excludes setup)", kernel),
            ("warp end-to-end (alloc + kernel + copy to numpy; excludes setup)", end_to_end),
            ("trimesh.sample.sample_surface (points + face ids, no normals)", None),
        ):
            seconds = trimesh_s if run is None else _median_seconds(run, repeats)
            rows.append(
                {
                    "name": name,
                    "device": "cpu" if run is None else device_name,
                    "samples": count,
                    "ms": 1e3 * seconds,
                    "samples_per_s": count / seconds,
                    "ratio_vs_trimesh": trimesh_s / seconds,
                }
            )
    return rows


def _print_table(rows: list[dict]) -> None:
    print(f"{'samples':>9} {'device':>7} {'ms':>10} {'samples/s':>12} {'vs trimesh':>10}  name")
    for row in rows:
        print(
            f"{row['samples']:>9} {row['device']:>7} {row['ms']:>10.3f} {row['samples_per_s']:>12.4g} "
            f"{row['ratio_vs_trimesh']:>10.2f}  {row['name']}"
        )


if __name__ == "__main__":
    devices = sys.argv[1:] or (["cpu"] + (["cuda:0"] if wp.is_cuda_available() else []))
    for device in devices:
        _print_table(bench_sampling(device))
