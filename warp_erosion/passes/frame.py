"""Per-frame housekeeping passes: reordering the particles, and the stability check."""

from __future__ import annotations

import warp as wp

from ..kernels import diagnostics as k_diagnostics
from ..kernels import fields as k_fields
from .registry import PassSpec


def _reorder_buffers(ws) -> dict:
    state = ws.state
    return {
        name: ws.scratch_array(f"reorder.{name}", getattr(state, name).shape, getattr(state, name).dtype)
        for name in state.PERSISTENT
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


def _reorder(ws) -> None:
    """Gather every persistent field into the neighbour grid's cell order, and copy it back into
    the same arrays (so captured graphs stay valid); the grid is rebuilt by the next pass."""
    state, order = ws.state, ws.neighbours.order
    with ws.counted("reorder"):
        for name, sorted_copy in _reorder_buffers(ws).items():
            array = getattr(state, name)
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
        block_dim=k_diagnostics.check_block_dim(ws.device),
    )
    wp.copy(extremes_host, extremes)
    wp.copy(non_finite_host, non_finite)



REORDER = PassSpec(
    "reorder",
    ("frame start",),
    "gather_field",
    lambda f: True,
    lambda sim: "particle arrays gathered into the neighbour grid's cell order each frame"
    + ("; it and the steps replayed as CUDA graphs" if sim.use_graph else ""),
    _reorder,
    why_not=lambda sim: "Simulation.reorder = False",
    prepare=_reorder_buffers,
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
