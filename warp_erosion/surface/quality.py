"""How close two surface meshes are: the numbers the comparison with splashsurf reports
(tests/test_surface_quality.py, docs/surface.md).

Symmetric Chamfer distance: the mean, over area-uniform samples of each mesh, of the distance to
the other mesh (point to triangle, by ``wp.mesh_query_point_no_sign`` on a BVH), averaged over
both directions; the Hausdorff-like maximum beside it. Enclosed volume by the divergence theorem.
Watertight / manifold: every edge shared by exactly two triangles, consistently wound (trimesh's
``is_watertight`` and ``is_winding_consistent``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

wp.set_module_options({"enable_backward": False})

__all__ = ["MeshComparison", "compare_meshes", "enclosed_volume", "surface_distances"]


@wp.kernel
def _distance_to_mesh(mesh: wp.uint64, points: wp.array(dtype=wp.vec3), out: wp.array(dtype=float)):
    t = wp.tid()
    x = points[t]
    q = wp.mesh_query_point_no_sign(mesh, x, 1.0e10)
    d = wp.length(wp.mesh_eval_position(mesh, q.face, q.u, q.v) - x)
    out[t] = wp.where(q.result, d, -1.0)


def enclosed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Σ v0 · (v1 × v2) / 6 in float64 [m³]."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    return float(np.einsum("ij,ij->i", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])).sum() / 6.0)


def _samples(vertices: np.ndarray, faces: np.ndarray, count: int, seed: int) -> np.ndarray:
    """Area-uniform points on a triangle mesh (Osada et al. 2002 §4.2)."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    rng = np.random.default_rng(seed)
    tri = rng.choice(len(f), size=count, p=area / area.sum())
    r1, r2 = np.sqrt(rng.random(count))[:, None], rng.random(count)[:, None]
    return a[tri] + r1 * ((1 - r2) * (b[tri] - a[tri]) + r2 * (c[tri] - a[tri]))


def surface_distances(
    points: np.ndarray, vertices: np.ndarray, faces: np.ndarray, device="cpu"
) -> np.ndarray:
    """Distance [m] from each point to the nearest point of the triangle mesh."""
    device = wp.get_device(device)
    mesh = wp.Mesh(
        wp.array(np.asarray(vertices, np.float32), dtype=wp.vec3, device=device),
        wp.array(np.asarray(faces, np.int32).reshape(-1), dtype=wp.int32, device=device),
    )
    pts = wp.array(np.asarray(points, np.float32), dtype=wp.vec3, device=device)
    out = wp.zeros(len(points), dtype=float, device=device)
    wp.launch(_distance_to_mesh, len(points), [mesh.id, pts], [out], device=device)
    return out.numpy().astype(np.float64)


@dataclass(frozen=True)
class MeshComparison:
    """Ours against a reference mesh: Chamfer and max distance [m], volumes [m³], checks."""

    chamfer: float
    max_distance: float
    volume: float
    reference_volume: float
    watertight: bool
    reference_watertight: bool

    @property
    def volume_difference(self) -> float:
        """|V − V_ref| / V_ref."""
        return abs(self.volume - self.reference_volume) / abs(self.reference_volume)


def _closed(vertices, faces) -> bool:
    import trimesh

    m = trimesh.Trimesh(vertices, np.asarray(faces).reshape(-1, 3), process=False)
    return bool(m.is_watertight and m.is_winding_consistent)


def compare_meshes(ours, reference, samples: int = 20000, device="cpu") -> MeshComparison:
    """``ours`` and ``reference``: (vertices, faces) pairs."""
    (va, fa), (vb, fb) = ours, reference
    pa, pb = _samples(va, fa, samples, 1), _samples(vb, fb, samples, 2)
    da = surface_distances(pa, vb, fb, device)
    db = surface_distances(pb, va, fa, device)
    return MeshComparison(
        chamfer=0.5 * (da.mean() + db.mean()),
        max_distance=float(max(da.max(), db.max())),
        volume=enclosed_volume(va, fa),
        reference_volume=enclosed_volume(vb, fb),
        watertight=_closed(va, fa),
        reference_watertight=_closed(vb, fb),
    )
