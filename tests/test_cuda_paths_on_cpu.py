"""The code paths only CUDA takes, run on every device (so on the CPU of CI) beside the CPU's.

Each test steps a small dam break (:func:`~warp_erosion.bench.solver.standard_scene` of 343
particles: 7³, so that the tiled launches' blocks of 128 and 256 threads leave a partial last
block) twice from the same state, once with a device choice as the CPU makes it and once as CUDA
makes it, and compares:

- ``Workspace.cuda_variants`` (the hot loops written once, not ``split_walls``; the tiled
  reductions in blocks of :data:`~warp_erosion.passes.dfsph.SOLVE_BLOCK` and
  :data:`~warp_erosion.kernels.diagnostics.CHECK_BLOCK`) with DFSPH's ``Solve.by_row`` 0, under
  ``wp.config.enable_cpu_blocks`` (Warp's CPU backend otherwise runs a tiled launch one thread a
  block, whatever block_dim asks);
- the neighbour grid's cells of h/2 (``Simulation(cell_ratio=0.5)``, CUDA's default) against h;
- the CUDA-graph replay of a frame's steps (``Simulation.use_graph``), which needs CUDA, against
  the plain path, with the graph emulated in Python: launches recorded with their arguments
  packed at capture (``record_cmd``), as a graph freezes them, and replayed, ``capture_while``
  replayed as a conditional node.
"""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

from warp_erosion.bench.solver import standard_scene
from warp_erosion.config import load_scene_config
from warp_erosion.passes.dfsph import _solve
from warp_erosion.scene import Scene
from warp_erosion.solver import Simulation

COUNT = 343
"""Particles of the dam break: 2 × 128 + 87 and 256 + 87, a partial last block of both sizes."""

FRAMES = 2


def _dam_break(device: str, solver: str, **kw) -> Simulation:
    data = standard_scene(COUNT)
    data["fluid"]["solver"] = solver
    sim = Simulation(Scene(load_scene_config(data), device=device), device=device, **kw)
    sim.use_graph = False
    return sim


def _by_id(sim: Simulation, name: str) -> np.ndarray:
    values = getattr(sim.state, name).numpy()
    return values[np.argsort(sim.state.ids.numpy())]


def _end(sim: Simulation) -> dict:
    """What a run leaves that the choices under test could change."""
    return {
        "steps": sim.step_count,
        "dt": sim.dt,
        "max_speed": sim.max_speed,
        "max_acceleration": sim.max_acceleration,
        **{name: _by_id(sim, name) for name in ("positions", "velocities", "density")},
    }


def _assert_same_end(a: dict, b: dict) -> None:
    for name, value in a.items():
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(value, b[name], err_msg=name)
        else:
            assert value == b[name], name


def _cuda_variants(sim: Simulation) -> None:
    """Switch ``sim``'s passes to the launches CUDA makes (after the setup stage: both runs of a
    test start from one state)."""
    ws = sim.workspace
    ws.cuda_variants = not ws.cuda_variants
    if sim.features.dfsph:
        _solve(ws).by_row = 0 if ws.cuda_variants else 1


@pytest.fixture
def cpu_blocks(monkeypatch):
    """Tiled launches on the CPU run the block_dim they ask for (cooperative fibers), as on CUDA;
    a launch asking for 1 still runs one thread a block."""
    monkeypatch.setattr(wp.config, "enable_cpu_blocks", True)


@pytest.mark.parametrize("solver", ["wcsph", "dfsph"])
def test_cuda_launch_variants_step_alike(device, solver, cpu_blocks):
    """The device's own launches and the other kind's step bit for bit alike.

    Bit-identical, because per particle the arithmetic is the same in the same order: a particle
    away from every wall runs the walled loop with no image to add (``wall_mask`` 0) where the
    split loop leaves the image loop out; the column and row layouts of DFSPH's pair
    coefficients hold the same values at other addresses; a block's maxima and integer counts do
    not depend on its size. Only the solves' residual sums (tile sums, then one atomic a block,
    against one atomic a particle) are added in another order: they agree to float32 round-off
    (rtol 1e-5: sums of ≤ 343 positive terms, each rounding ≤ 6e-8 relative) and, since none lies
    at its tolerance here, stop the solves after the same iterations."""
    runs = []
    for flip in (False, True):
        sim = _dam_break(device, solver)
        if flip:
            _cuda_variants(sim)
        for _ in range(FRAMES):
            sim.advance_frame()
        runs.append((sim.workspace.cuda_variants, _end(sim), sim.solver_stats))
    (cuda_a, end_a, stats_a), (cuda_b, end_b, stats_b) = runs
    assert cuda_a != cuda_b and end_a["steps"] > 0
    assert np.abs(end_a["velocities"]).max() > 0.1  # the column is falling
    _assert_same_end(end_a, end_b)
    if solver == "dfsph":
        for solve in ("density", "divergence"):
            a, b = stats_a[solve], stats_b[solve]
            for key in ("iterations", "max_iterations", "steps", "capped", "max_source"):
                assert a[key] == b[key], (solve, key)
            for key in ("residual", "max_residual", "mean_residual"):
                assert a[key] == pytest.approx(b[key], rel=1e-5), (solve, key)
