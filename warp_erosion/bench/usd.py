"""The ``usd`` rows: cost per frame of the USD particle cache (:mod:`warp_erosion.output.usd`), in time
and disk.

Run ``python -m warp_erosion.bench.usd`` for the table. Each frame holds two groups whose counts change
from frame to frame, as erosion turns solid into fluid: ``fluid`` and ``solid``, with positions,
velocities, ids and a scalar width (the writer adds extent and the default displayColor). The
``all_fields`` rows add normals, density, pressure, phase and per-point colours.

``single_layer`` rows (``single_layer_baseline=True``) time the rejected alternative for comparison:
one Points prim with the same attributes (no extent) added to one layer that is saved after every frame;
their ``bytes_per_frame`` is the final file size over the frame count. (A crate layer appends in place
when saved, so its cost does not grow, but a process killed during ``Save()`` can leave a file that no
longer opens at all; a text layer is rewritten whole, so its cost grows with every frame.)
"""

from __future__ import annotations

import argparse
import re
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from pxr import Sdf, Vt

from warp_erosion.model import FLUID, SOLID
from warp_erosion.output.usd import UsdCacheWriter

__all__ = ["bench_usd"]


def _frame_groups(
    base: np.ndarray, velocity: np.ndarray, frame: int, frames: int, all_fields: bool
) -> dict[str, dict[str, np.ndarray]]:
    """Particles 0..k are fluid and the rest solid; k grows each frame (erosion)."""
    count = len(base)
    fluid_count = count // 4 + (count // 2) * frame // max(frames, 1)
    positions = base + np.float32(frame / 24.0) * velocity
    ids = np.arange(count, dtype=np.int64)
    groups = {}
    for name, part in (("fluid", slice(0, fluid_count)), ("solid", slice(fluid_count, count))):
        group = {
            "positions": positions[part],
            "velocities": velocity[part],
            "ids": ids[part],
            "widths": 0.01,
        }
        if all_fields:
            n = len(group["ids"])
            group["normals"] = np.broadcast_to(np.array([0, 1, 0], np.float32), (n, 3))
            group["density"] = np.full(n, 1000.0, np.float32)
            group["pressure"] = positions[part, 1] * 9.81e3
            group["phase"] = np.full(n, FLUID if name == "fluid" else SOLID, np.int32)
            group["colors"] = np.abs(velocity[part])
        groups[name] = group
    return groups


def _frame_layers(frames_dir: Path, root: Path) -> list[Path]:
    """The frame layers of the cache at ``root``: the files ``<stem>.<frame number><suffix>`` in its
    ``frames_dir`` (not its manifest or static layer)."""
    name = re.compile(rf"{re.escape(root.stem)}\.\d+{re.escape(root.suffix)}")
    return sorted(p for p in frames_dir.iterdir() if name.fullmatch(p.name))


def _bench_writer(
    directory: Path, name: str, count: int, frames: int, file_format: str, all_fields: bool
) -> dict:
    rng = np.random.default_rng(count)
    base = rng.random((count, 3), dtype=np.float32)
    velocity = rng.standard_normal((count, 3), dtype=np.float32)
    inputs = [_frame_groups(base, velocity, f, frames, all_fields) for f in range(frames)]
    path = directory / f"{name}_{count}.{file_format}"
    seconds = []
    with UsdCacheWriter(path, fps=24.0) as writer:
        for frame, groups in enumerate(inputs):
            start = time.perf_counter()
            writer.write_frame(frame, groups)
            seconds.append(time.perf_counter() - start)
    frame_bytes = [layer.stat().st_size for layer in _frame_layers(writer.frames_dir, path)]
    if len(frame_bytes) != frames:
        raise RuntimeError(f"found {len(frame_bytes)} frame layers in {writer.frames_dir}, wrote {frames}")
    return {
        "name": name,
        "points": count,
        "ms_per_frame": 1e3 * statistics.median(seconds),
        "bytes_per_frame": int(statistics.mean(frame_bytes)),
        "root_bytes": path.stat().st_size,
    }


def _bench_single_layer(directory: Path, count: int, frames: int, file_format: str) -> dict:
    """Baseline: every frame's samples go into one layer, saved after each frame."""
    rng = np.random.default_rng(count)
    base = rng.random((count, 3), dtype=np.float32)
    velocity = rng.standard_normal((count, 3), dtype=np.float32)
    path = directory / f"single_layer_{count}.{file_format}"
    layer = Sdf.Layer.CreateNew(str(path))
    prim = Sdf.PrimSpec(layer.pseudoRoot, "points", Sdf.SpecifierDef, "Points")
    points = Sdf.AttributeSpec(prim, "points", Sdf.ValueTypeNames.Point3fArray)
    velocities = Sdf.AttributeSpec(prim, "velocities", Sdf.ValueTypeNames.Vector3fArray)
    ids = Sdf.AttributeSpec(prim, "ids", Sdf.ValueTypeNames.Int64Array)
    widths = Sdf.AttributeSpec(prim, "widths", Sdf.ValueTypeNames.FloatArray)
    colors = Sdf.AttributeSpec(prim, "primvars:displayColor", Sdf.ValueTypeNames.Color3fArray)
    vt_ids = Vt.Int64Array.FromNumpy(np.arange(count, dtype=np.int64))
    vt_widths = Vt.FloatArray.FromNumpy(np.full(count, 0.01, np.float32))
    vt_colors = Vt.Vec3fArray.FromNumpy(np.full((count, 3), 0.5, np.float32))
    seconds, sizes = [], []
    for frame in range(frames):
        positions = base + np.float32(frame / 24.0) * velocity
        start = time.perf_counter()
        with Sdf.ChangeBlock():
            layer.SetTimeSample(points.path, frame, Vt.Vec3fArray.FromNumpy(positions))
            layer.SetTimeSample(velocities.path, frame, Vt.Vec3fArray.FromNumpy(velocity))
            layer.SetTimeSample(ids.path, frame, vt_ids)
            layer.SetTimeSample(widths.path, frame, vt_widths)
            layer.SetTimeSample(colors.path, frame, vt_colors)
            layer.endTimeCode = frame
        layer.Save()
        seconds.append(time.perf_counter() - start)
        sizes.append(path.stat().st_size)
    return {
        "name": f"{file_format}_single_layer",
        "points": count,
        "ms_per_frame": 1e3 * statistics.median(seconds),
        "bytes_per_frame": int(sizes[-1] / frames),
        "ms_last_frame": 1e3 * seconds[-1],
    }


def bench_usd(
    sizes=(10**5, 10**6),
    frames: int = 5,
    tmpdir: str | None = None,
    *,
    usda_max_points: int = 10**5,
    all_fields: bool = True,
    single_layer_baseline: bool = False,
) -> list[dict]:
    """Time ``UsdCacheWriter.write_frame`` and measure the disk used per frame.

    Args:
        sizes: particle counts per frame (fluid + solid).
        frames: frames written per case; ``ms_per_frame`` is their median.
        tmpdir: where the caches go; a temporary directory (removed afterwards) if None.
        usda_max_points: sizes up to this also run with ``.usda`` frame layers.
        all_fields: also run with every optional field (``usdc_all_fields`` rows).
        single_layer_baseline: also time one layer saved every frame (``*_single_layer`` rows).

    Returns:
        rows with ``name``, ``points``, ``ms_per_frame``, ``bytes_per_frame`` (the frame layer's size on
        disk; the root layer is rewritten in place, its size is ``root_bytes``).
    """
    rows: list[dict] = []
    with tempfile.TemporaryDirectory(dir=tmpdir) as scratch:
        directory = Path(scratch)
        for count in sizes:
            rows.append(_bench_writer(directory, "usdc", count, frames, "usdc", False))
            if all_fields:
                rows.append(_bench_writer(directory, "usdc_all_fields", count, frames, "usdc", True))
            if count <= usda_max_points:
                rows.append(_bench_writer(directory, "usda", count, frames, "usda", False))
            if single_layer_baseline:
                rows.append(_bench_single_layer(directory, count, frames, "usdc"))
                if count <= usda_max_points:
                    rows.append(_bench_single_layer(directory, count, frames, "usda"))
            for entry in directory.iterdir():  # keep the disk footprint to one size at a time
                shutil.rmtree(entry) if entry.is_dir() else entry.unlink()
    return rows


def _print_table(rows: list[dict]) -> None:
    print(f"{'name':<20} {'points':>9} {'ms/frame':>9} {'MB/frame':>9} {'B/point':>8}")
    for row in rows:
        print(
            f"{row['name']:<20} {row['points']:>9} {row['ms_per_frame']:>9.1f} "
            f"{row['bytes_per_frame'] / 1e6:>9.2f} {row['bytes_per_frame'] / row['points']:>8.1f}"
        )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[10**5, 10**6])
    parser.add_argument("--frames", type=int, default=5)
    parser.add_argument("--tmpdir", default=None)
    parser.add_argument("--single-layer-baseline", action="store_true")
    args = parser.parse_args(argv)
    _print_table(
        bench_usd(args.sizes, args.frames, args.tmpdir, single_layer_baseline=args.single_layer_baseline)
    )


if __name__ == "__main__":
    main()
