"""Time-sampled transforms of context meshes: a moving solid's pose in the USD cache.

A moving ``[[solid]]``'s mesh prim (``/World/<name>_mesh``) is defined once with an identity
``xformOp:transform`` (and its ``xformOpOrder``) in the static layer; each frame layer then holds
that frame's pose as a time sample of the same attribute, declared in the clip manifest so the
value clips carry it. The samples' points are written in world space as before; the transform
moves the mesh drawn beside them.
"""

from __future__ import annotations

import numpy as np
from pxr import Gf, Sdf

from .usd_schema import as_numpy, check_finite

TRANSFORM = "xformOp:transform"
"""The attribute each frame's pose is a time sample of."""


def gf_matrix(transform, length_scale: float, where: str) -> Gf.Matrix4d:
    """A 4×4 column-vector transform (translation in the last column, metres) as the row-vector
    Gf matrix USD stores, its translation in stage units."""
    m = np.array(as_numpy(transform), dtype=np.float64)
    if m.shape != (4, 4):
        raise ValueError(f"{where}: transform must be 4x4, got {m.shape}")
    check_finite(m, where)
    m[:3, 3] *= length_scale
    return Gf.Matrix4d(*m.T.ravel().tolist())


def prepare_transforms(transforms, mesh_names, length_scale: float, frame: int) -> dict[str, Gf.Matrix4d]:
    """``write_frame``'s transforms checked (meshes of the cache, finite 4×4) and converted."""
    out = {}
    for name, m in transforms.items():
        if name not in mesh_names:
            raise ValueError(f"transforms: {name!r} is not a mesh of this cache (add_mesh)")
        out[name] = gf_matrix(m, length_scale, f"mesh {name!r} transform at frame {frame}")
    return out


def declare_transform(prim: Sdf.PrimSpec) -> Sdf.AttributeSpec:
    """The ``xformOp:transform`` attribute spec on ``prim``, made if missing."""
    spec = prim.attributes.get(TRANSFORM)
    if spec is None:
        spec = Sdf.AttributeSpec(prim, TRANSFORM, Sdf.ValueTypeNames.Matrix4d)
    return spec


def write_transforms(world: Sdf.PrimSpec, frame: int, transforms: dict[str, Gf.Matrix4d]) -> None:
    """Each mesh's pose as a time sample at ``frame`` under ``world`` of a frame layer."""
    layer = world.layer
    for name, matrix in transforms.items():
        prim = world.nameChildren.get(name) or Sdf.PrimSpec(world, name, Sdf.SpecifierOver)
        layer.SetTimeSample(declare_transform(prim).path, frame, matrix)


def declare_in_manifest(manifest_world: Sdf.PrimSpec, names) -> None:
    for name in names:
        prim = manifest_world.nameChildren.get(name) or Sdf.PrimSpec(manifest_world, name, Sdf.SpecifierOver)
        declare_transform(prim)
