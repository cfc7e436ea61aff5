"""Conversion of the renderer's inputs (NumPy or Warp arrays, or one value for all splats) to the
device arrays its kernels read, and the hash grid its neighbour searches use."""

from __future__ import annotations

from typing import Any

import numpy as np
import warp as wp


def device_array(values: Any, dtype: Any, device: wp.Device, name: str, count: int | None = None):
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


def per_splat(values: Any, count: int, width: int, default: Any, name: str) -> Any:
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


def splat_count(positions: Any) -> int:
    """Number of splats in ``positions``, checked before anything is copied to the device (an empty
    input of any shape is 0, so a frame with no particles needs no kernel)."""
    if isinstance(positions, wp.array):
        return positions.shape[0]
    arr = np.asarray(positions)
    if arr.size == 0:
        return 0
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"positions must have shape (N, 3), got {arr.shape}")
    return arr.shape[0]


def hash_grid(points: wp.array, cell: float, device: wp.Device) -> wp.HashGrid:
    """A ``wp.HashGrid`` of cell ``cell`` [m] over ``points``, built. The renderer works on any point
    cloud, not only a simulation's domain, so it hashes rather than using the solver's dense grid."""
    grid = wp.HashGrid(128, 128, 128, device=device)
    grid.build(points, cell)
    return grid
