"""The renderer's reference: a ray cast of the source mesh through the same pixel rays, and the hole
ratio and silhouette IoU of a splat frame against it."""

from __future__ import annotations

from typing import Any

import numpy as np
import warp as wp

from warp_erosion.kernels import splat as _splat

from .camera import Camera, pinhole_view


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
        inputs=[mesh.id, pinhole_view(camera)],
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
