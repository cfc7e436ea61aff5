"""Per-frame housekeeping passes: reordering the particles, the stability check, and the count of
fluid particles that got inside a solid."""

from __future__ import annotations

import warp as wp

from ..kernels import diagnostics as k_diagnostics
from ..kernels import fields as k_fields
from .registry import PassSpec


def _reordered(ws) -> dict:
    """The arrays the reorder gathers: every persistent field, and the workspace's carried arrays."""
    state = ws.state
    return {name: getattr(state, name) for name in state.PERSISTENT} | {
        f"carried.{name}": array for name, array in ws.carried.items()
    }


def reorder_buffers(ws) -> dict:
    """The reorder's gather target for each array it gathers: a typed view of one byte buffer as
    large as the largest of them (each array is gathered into it and copied back in turn, so one
    buffer serves all, where one per field took 112 B a particle). The buffer is the neighbour
    grid's :attr:`~warp_erosion.neighbours.NeighbourGrid.spare`, free between builds (the
    reorder runs after one and the grid is rebuilt after it), where that is large enough, as
    for every field of :mod:`~warp_erosion.kernels.fields` (12 B at most); else one made, or
    grown, on first use: a pass that adds a carried array calls this in its ``prepare`` so that
    nothing is allocated inside a captured graph."""
    arrays = _reordered(ws)
    need = max((a.capacity for a in arrays.values()), default=0)
    buffer = ws.neighbours.spare
    if buffer.capacity < need:
        buffer = ws.scratch.get("reorder.buffer")
        if buffer is None or buffer.capacity < need:
            ws.scratch.pop("reorder.buffer", None)
            buffer = ws.scratch_array("reorder.buffer", need, wp.uint8)
    return {
        name: wp.array(ptr=buffer.ptr, dtype=a.dtype, shape=a.shape, capacity=a.capacity, device=ws.device)
        for name, a in arrays.items()
        if a.size
    }


def _check_buffers(ws) -> tuple:
    return (
        ws.scratch_array("check.extremes", 2, float),
        ws.scratch_array("check.non_finite", 1, wp.int32),
        ws.scratch_array("check.extremes_host", 2, float, host=True),
        ws.scratch_array("check.non_finite_host", 1, wp.int32, host=True),
    )


def check_results(ws) -> tuple[int, float, float]:
    """(non-finite count, max speed, max |a|) of the last check, once the device has synced."""
    _, _, extremes_host, non_finite_host = _check_buffers(ws)
    speed, accel = (float(v) for v in extremes_host.numpy())
    return int(non_finite_host.numpy()[0]), speed, accel


def _inside_buffers(ws) -> tuple:
    return (
        ws.scratch_array("inside.count", 1, wp.int32),
        ws.scratch_array("inside.count_host", 1, wp.int32, host=True),
    )


def _prepare_inside(ws) -> None:
    _, count_host = _inside_buffers(ws)
    count_host.fill_(-1)  # not counted yet


def fluid_in_solids(ws) -> int | None:
    """Fluid particles found inside a solid at the last frame's end (the ``fluid_in_solids``
    pass), or None where the pass has not run (no solids, or no frame finished yet)."""
    if "inside.count_host" not in ws.scratch:
        return None
    wp.synchronize_device(ws.device)
    count = int(ws.scratch["inside.count_host"].numpy()[0])
    return count if count >= 0 else None


def _reorder(ws) -> None:
    """Gather every persistent field into the neighbour grid's cell order, and copy it back into
    the same arrays (so captured graphs stay valid); the grid is rebuilt by the next pass."""
    order, arrays = ws.neighbours.order, _reordered(ws)
    with ws.counted("reorder"):
        for name, sorted_copy in reorder_buffers(ws).items():
            array = arrays[name]
            wp.launch(k_fields.gather_field, ws.particle_count, [order, array, sorted_copy], device=ws.device)
            wp.copy(array, sorted_copy)


def _stability_check(ws) -> None:
    """Fluid maxima (speed, |a|) and a count of non-finite values, copied asynchronously into
    pinned host memory (the time loop reads them after one sync)."""
    extremes, non_finite, extremes_host, non_finite_host = _check_buffers(ws)
    extremes.zero_()
    non_finite.zero_()
    ws.launch(
        "stability_check",
        k_diagnostics.check_fluid_state,
        [ws.particle_count, ws.state.struct, extremes, non_finite],
        block_dim=k_diagnostics.check_block_dim(ws.cuda_variants),
    )
    wp.copy(extremes_host, extremes)
    wp.copy(non_finite_host, non_finite)


def _count_fluid_in_solids(ws) -> None:
    """One launch over the particles in cell order, the count copied asynchronously into pinned
    host memory (read by :func:`fluid_in_solids` after the frame's stability check synced).
    Measured on the default scene on the 2-core CPU: 7 ms, a quarter of a step's 26 ms, 0.5% of
    a frame of 50 steps."""
    count, count_host = _inside_buffers(ws)
    count.zero_()
    ws.launch(
        "fluid_in_solids",
        k_diagnostics.fluid_in_solids_kernel(ws.features.periodic),
        [ws.model, ws.grid, ws.state.struct, count],
    )
    wp.copy(count_host, count)


REORDER = PassSpec(
    "reorder",
    ("frame start",),
    "gather_field",
    lambda f: True,
    lambda sim: (
        "particle arrays gathered into the neighbour grid's cell order each frame"
        + ("; it and the steps replayed as CUDA graphs" if sim.use_graph else "")
    ),
    _reorder,
    why_not=lambda sim: "Simulation.reorder = False",
    prepare=reorder_buffers,
)


STABILITY_CHECK = PassSpec(
    "stability_check",
    ("check",),
    "check_fluid_state",
    lambda f: True,
    lambda sim: (
        f"every {sim.check_interval} steps and each frame: NaN/Inf, "
        f"speed > {sim.config.simulation.max_speed:g} m/s"
    ),
    _stability_check,
    prepare=_check_buffers,
)


FLUID_IN_SOLIDS = PassSpec(
    "fluid_in_solids",
    ("frame end",),
    "count_fluid_in_solids",
    lambda f: f.solids,
    lambda sim: (
        "fluid particles inside a solid counted once a frame (fluid that outran the pressure, "
        "e.g. faster than the sound speed, tunnels through): logged, and named on a blow-up"
    ),
    _count_fluid_in_solids,
    why_not=lambda sim: "no solids",
    prepare=_prepare_inside,
)
