"""The size of a scene before anything is sampled: its particle count from the block volumes and
the meshes, the solver's device bytes per particle read off its own layout (the field list, the
packed scratch, the neighbour grid), and the refusal of a scene too large for :data:`MAX_PARTICLES`
or for the device's memory (:func:`check_scene_size`). Particle assembly (assembly.py) calls it
first.
"""

from __future__ import annotations

import functools
import math
import os
from typing import TYPE_CHECKING

import numpy as np
import warp as wp

from ..config import SceneConfig, SceneError
from ..mesh import TriangleMesh
from ..neighbours import NeighbourGrid, grid_shape
from .sources import spare_slots

if TYPE_CHECKING:
    from .assembly import PlacedMesh

__all__ = [
    "MAX_PARTICLES",
    "check_particle_count",
    "check_scene_size",
    "device_memory_bytes",
    "estimated_particle_counts",
    "option_bytes_per_particle",
    "scene_bytes_per_particle",
    "solver_bytes_per_particle",
    "solver_memory_bytes",
]

MAX_PARTICLES = 120_000_000
"""Most particles a scene may hold, fluid and solid samples of every block and object together
(10⁸ with a margin: issue 17's size for one 80 GB GPU, 280 B each fluid-only, 120 B without neighbour lists); beyond
this, or beyond the device's memory (:func:`check_scene_size`), a scene is refused before anything
is sampled. Each block or
object on its own is also held to it, since its sampling lattice is allocated whole."""


def check_particle_count(count: float, where: str, what: str) -> None:
    """Refuse a block or object that would produce more than :data:`MAX_PARTICLES`, before
    anything of that size is allocated."""
    if not count <= MAX_PARTICLES:  # also catches inf and NaN
        raise SceneError(
            f"{where}: {what} would give ~{count:.3g} particles, more than the limit of "
            f"{MAX_PARTICLES:.3g}; use a larger spacing or a smaller region"
        )


# --------------------------------------------------------------------------------------------
# Size and memory, before anything is sampled
# --------------------------------------------------------------------------------------------


@functools.cache
def _grid_bytes_per_particle() -> int:
    """Bytes per particle of the neighbour grid's per-particle arrays, read off two small grids
    of one cell on the CPU (so the count follows :class:`NeighbourGrid` as it is; the views of
    one buffer count once, :func:`distinct_bytes`)."""
    n = 64

    def held(count: int) -> int:
        grid = NeighbourGrid((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), 2.0, count, "cpu")
        return distinct_bytes(a for a in vars(grid).values() if isinstance(a, wp.array))

    return (held(2 * n) - held(n)) // n


def distinct_bytes(arrays) -> int:
    """Bytes of the memory that the Warp ``arrays`` cover: the union of their byte ranges, so
    that views of one buffer (typed views, slices) and an array met twice count once."""
    ranges = sorted((int(a.ptr), int(a.ptr) + int(a.capacity)) for a in arrays if a.ptr is not None)
    total, reach = 0, 0
    for start, end in ranges:
        total += max(end - max(start, reach), 0)
        reach = max(reach, end)
    return total


@functools.cache
def _solid_field_bytes() -> int:
    """Bytes per particle of the solid samples' own fields (kernels/fields.py ``SOLID_ONLY``)."""
    from ..kernels.fields import FIELDS, SOLIDS

    return sum(wp.types.type_size_in_bytes(f.dtype) for f in FIELDS if f.needed_for == SOLIDS)


OPTIONAL_PACKED = ("correction", "surface")  # allocated only when asked: option_bytes_per_particle


def option_bytes_per_particle(config: SceneConfig) -> int:
    """Device bytes per particle of the options a scene switches on: the Bonet & Lok matrices
    (a mat33, ``[fluid].gradient_correction``), the Akinci 2013 normals (a vec3, σ > 0), with
    solids the solid samples' own fields (``Field.needed_for`` "solids", 52 B) and their packed
    normal and depth for the no-slip friction (a vec4), and the
    conditional scratch fields (``Field.needed_for``): the XSPH velocity (a vec3, XSPH > 0) and
    a' kept apart from a (a vec3, with surface tension or the DFSPH solver); and the DFSPH
    solve's own arrays, 1,024 B at h = 2 spacings, most of it its per-pair coefficients."""
    fluid = config.fluid
    extra = 36 if fluid.gradient_correction != "none" else 0
    if fluid.surface_tension > 0.0 and fluid.surface_tension_model == "akinci2013":
        extra += 12
    if config.solid:
        extra += 16 + _solid_field_bytes()
    if fluid.xsph > 0.0:
        extra += 12
    if fluid.surface_tension > 0.0 or fluid.solver == "dfsph":
        extra += 12
    if fluid.solver == "dfsph":
        from ..passes.workspace import default_list_capacity

        # α, θ, Σκ, support, ∇ and the carried κ of the solve, the Chebyshev step's v and Σκ
        # before the last update, the realised velocity and the neighbours' image correction of
        # the density prediction (kernels/dfsph_wall.py); two vec3 pair coefficients for each
        # list entry (G_e, H_e: passes/dfsph.py)
        extra += 64 + 24 * default_list_capacity(fluid.smoothing_ratio)
    return extra


def solver_bytes_per_particle(smoothing_ratio: float, list_capacity: int | None = None) -> int:
    """Device bytes the solver allocates per particle at ``smoothing_ratio`` = h / spacing,
    from its layout: every field of :data:`~warp_erosion.kernels.fields.FIELDS` (the
    conditional ones, solid-only and scratch, are :func:`option_bytes_per_particle`'s), the frame reorder's one
    buffer (the largest persistent field, none where the neighbour grid's spare buffer holds
    it), the neighbour grid's per-particle arrays, and the
    packed scratch of :class:`~warp_erosion.kernels.model.Packed` with its neighbour lists
    (``list_capacity`` int32 entries a particle, default ``default_list_capacity``;
    ``surface``, 16 B, only with ``solids``, as the workspace allocates it). 280 B at h = 2
    spacings with lists, 120 B without (docs/performance.md)."""
    from ..kernels.fields import FIELDS
    from ..kernels.model import Packed
    from ..passes.workspace import default_list_capacity

    size = wp.types.type_size_in_bytes
    fields = sum(size(f.dtype) for f in FIELDS if not f.needed_for)
    reorder = max(size(f.dtype) for f in FIELDS if f.persistent)
    if reorder <= NeighbourGrid.SPARE_BYTES:
        reorder = 0  # gathered into the grid's spare buffer (passes/frame.py)
    lists = default_list_capacity(smoothing_ratio) if list_capacity is None else list_capacity
    packed = sum(
        size(v.type.dtype) * (lists if name == "neighbours" else 1)
        for name, v in Packed.vars.items()
        if name not in OPTIONAL_PACKED
    )
    return fields + reorder + packed + _grid_bytes_per_particle()


def scene_bytes_per_particle(config: SceneConfig) -> int:
    """Device bytes per particle of ``config``: the solver's layout with its default neighbour
    lists, and the scene's options."""
    ratio = config.fluid.smoothing_ratio
    return solver_bytes_per_particle(ratio) + option_bytes_per_particle(config)


def solver_memory_bytes(count: float, config: SceneConfig) -> float:
    """Device bytes for ``count`` particles of ``config``: :func:`scene_bytes_per_particle` each,
    and one int32 per cell of the neighbour grid over the domain at cells of h/2 (the finer of
    the solver's defaults; the grid caps its cells per particle, :func:`grid_shape`)."""
    h = config.fluid.smoothing_length
    _, dims = grid_shape(config.domain.lower, config.domain.upper, 0.5 * h, int(min(count, 2**62)))
    return count * scene_bytes_per_particle(config) + 4.0 * math.prod(dims)


def device_memory_bytes(device) -> int:
    """Total memory of ``device``: the GPU's for CUDA, the host's RAM for the CPU (0 where the
    platform does not say, and then nothing is checked against it)."""
    device = wp.get_device(device)
    if device.is_cuda:
        return int(device.total_memory)
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):
        return 0


def _mesh_count(mesh: TriangleMesh, spacing: float) -> float:
    """Lattice nodes inside a mesh: its enclosed volume / spacing³ when it is closed (what the
    sampler gives, to a few per cent), else the nodes of its bounding box."""
    with np.errstate(all="ignore"):
        if mesh.is_closed:
            return abs(mesh.volume) / spacing**3
        return float(np.prod(np.ceil(np.ptp(mesh.bounds, axis=0) / spacing) + 1))


def estimated_particle_counts(
    config: SceneConfig, meshes: dict[str, PlacedMesh]
) -> list[tuple[str, str, float, float]]:
    """(location, spacing key, spacing, estimated count) of every block and solid, from their
    volumes (areas for surface sampling) over the spacing, before anything is sampled. Fluid
    that a solid displaces is counted: an upper bound where they overlap."""
    fluid = config.fluid
    s = fluid.spacing
    out = []
    for k, block in enumerate(fluid.block):
        where = f"[fluid.block][{k}]"
        if block.shape == "box":
            extent = [(hi - lo) / s for lo, hi in zip(block.lower, block.upper, strict=True)]
            count = math.prod(max(0.0, math.floor(e + 1e-6)) for e in extent)
        elif block.shape == "sphere":
            count = 4.0 / 3.0 * math.pi * (block.radius / s) ** 3
        else:
            count = _mesh_count(meshes[where].mesh, s)
        out.append((where, "[fluid].spacing", s, float(count)))
    for k, solid in enumerate(config.solid):
        where = f"[solid][{k}]"
        spacing = solid.spacing or s
        key = f"{where}.spacing" if solid.spacing else "[fluid].spacing"
        mesh = meshes[where].mesh
        count = (
            _mesh_count(mesh, spacing) if solid.sampling == "volume" else math.ceil(mesh.area / spacing**2)
        )
        out.append((where, key, spacing, float(count)))
    return out


def check_scene_size(config: SceneConfig, meshes: dict[str, PlacedMesh], device=None) -> None:
    """Refuse a scene whose particles, all blocks and objects together, would exceed
    :data:`MAX_PARTICLES` or the memory of ``device`` (:func:`solver_memory_bytes` against
    :func:`device_memory_bytes`), before anything is sampled. The message blames the spacing of
    the largest part."""
    counts = estimated_particle_counts(config, meshes)
    total = sum(c[3] for c in counts)
    spare = spare_slots(config, int(min(total, 2**62)))
    if spare:  # the inactive slots of the emitters, blamed on the capacity that sets them
        counts.append(
            ("[simulation].capacity", "[simulation].capacity", config.simulation.capacity, float(spare))
        )
        total += spare
    largest = sorted(counts, key=lambda c: -c[3])
    _, key, spacing, _ = largest[0]
    parts = ", ".join(f"{where} ~{count:.3g}" for where, _, _, count in largest[:3])
    if not total <= MAX_PARTICLES:  # also catches inf and NaN
        raise SceneError(
            f"{key} = {spacing!r}: the scene would hold ~{total:.3g} particles ({parts}), more than the "
            f"limit of {MAX_PARTICLES:.3g}; use a larger spacing, or smaller blocks and objects"
        )
    device = wp.get_device(device)
    need, have = solver_memory_bytes(total, config), device_memory_bytes(device)
    if have and need > have:
        per = scene_bytes_per_particle(config)
        raise SceneError(
            f"{key} = {spacing!r}: the scene's ~{total:.3g} particles ({parts}) need ~{need / 2**30:.3g} GiB "
            f"on {device} ({per} B each), more than its {have / 2**30:.3g} GiB; use a larger spacing, or "
            "smaller blocks and objects"
        )
