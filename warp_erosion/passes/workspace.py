"""What the passes launch on: the device data of one simulation, and the launch bookkeeping.

A :class:`Workspace` holds the model struct, the particle state, the neighbour grid, the packed
scratch of the hot loops and the kernels the scene's features compile; passes
(:mod:`warp_erosion.passes`) read and launch on it, and only the time loop (the
:class:`~warp_erosion.solver.Simulation`) sets its step inputs.
"""

from __future__ import annotations

import math
import time
from collections import Counter

import warp as wp

from ..errors import InputError
from ..kernels.model import Packed
from ..model.features import Features
from ..model.state import ParticleState
from ..neighbours import NeighbourGrid
from .registry import field_uses


def default_list_capacity(smoothing_ratio: float) -> int:
    """Neighbour-list entries per particle: the lattice sites within h of a particle,
    (4/3)π (h/spacing)³ (about 34 at h = 2 spacings: capacity 40), rounded up to a multiple of
    8, at least 32. A particle with more neighbours (a fluid compressed, or crowded by solid
    samples) is searched again over the grid, in the list's order, so the capacity changes the
    speed, never the results. Measured on the 2-core CPU (docs/performance.md, 2026-12-18): 40
    entries where 56 were (1.5 × the sites) save 64 B a particle, at the same step times in
    the standard dam break after 0.25 s (0.006% of its particles overflow) and the default bunny
    scene (2.7%); 32 overflow 37% of the dam break and cost 18%."""
    sites = 4.0 / 3.0 * math.pi * float(smoothing_ratio) ** 3
    return max(32, 8 * math.ceil(sites / 8.0))


def check_list_capacity(list_capacity) -> int:
    """``list_capacity`` as given to the API: a whole number ≥ 0, else an InputError."""
    ok = isinstance(list_capacity, int) and not isinstance(list_capacity, bool) and list_capacity >= 0
    if not ok:
        raise InputError(f"list_capacity = {list_capacity!r}: expected a whole number ≥ 0 (0: no lists)")
    return list_capacity


class Workspace:
    """The device data of one simulation (see the module docstring).

    Step inputs, set by the time loop before a stage runs: ``stage`` (its name), ``dt`` (the
    step [s]; 0 outside a step), ``erosion_dt`` (time the erosion law covers this step, 0: not
    due), ``detached`` (samples detached in this frame's detach pass), ``clock`` ((frame,
    step count) of the frame that ends, set before the "frame end" stage).
    """

    def __init__(self, scene, model, features: Features, device, *, cell_size: float, list_capacity: int):
        self.scene = scene
        self.config = scene.config
        self.model = model
        self.features = features
        self.device = device
        self.cuda_variants = wp.get_device(device).is_cuda
        """Launch the passes' CUDA variants: the hot loops written once (not ``split_walls``),
        DFSPH's pair coefficients in the lists' column layout, the tiled reductions in blocks of
        128 and 256 threads. The device's kind; the CPU suite sets it on the CPU (with
        ``wp.config.enable_cpu_blocks``) to run the CUDA variants (tests/test_cuda_paths_on_cpu.py)."""
        self.state = ParticleState(scene.particles, device, field_uses(features))
        n = self.state.particle_count
        self.particle_count = n
        cfg = scene.config
        self.neighbours = NeighbourGrid(
            cfg.domain.lower, cfg.domain.upper, cell_size, n, device, periodic=features.periodic
        )
        self.neighbours.parking = features.parking
        self.grid = self.neighbours.grid
        self.list_capacity = check_list_capacity(list_capacity)
        packed = Packed()
        packed.points = wp.zeros(n, dtype=wp.vec4, device=device)
        packed.motion = wp.zeros(n, dtype=wp.vec4, device=device)
        packed.terms = wp.zeros(n, dtype=wp.vec2, device=device)
        packed.surface = wp.zeros(n if features.solids else 0, dtype=wp.vec4, device=device)
        packed.neighbours = wp.zeros((self.list_capacity, n), dtype=wp.int32, device=device)
        packed.neighbour_count = wp.zeros(n, dtype=wp.int32, device=device)
        self.packed = packed
        self.stage = "setup"
        self.dt = 0.0
        self.erosion_dt = 0.0
        self.detached = 0
        self.time = 0.0
        """Simulated time at the start of the stage (a step's start) [s]."""
        self.sources = None
        """The emitters', sinks' and moving solids' host state (passes/sources.py), or None."""
        self.clock: tuple[int, int] | None = None
        self.surfaces = None
        """The surface meshes' state (:class:`warp_erosion.surface.frame.Surfaces`), made by the
        surface pass or the first ``Simulation.surface_meshes()``."""
        self.launch_counts: Counter[str] = Counter()
        self.pass_seconds: Counter[str] | None = None  # set while profiling
        self.scratch: dict[str, wp.array] = {}
        """Device buffers the passes own, made on first use (:meth:`scratch_array`)."""
        self.carried: dict[str, wp.array] = {}
        """Per-particle arrays a pass carries from step to step besides the persistent fields
        (:meth:`carried_array`): reordered with them and saved in checkpoints."""

    @property
    def split_walls(self) -> bool:
        """The hot loops written twice, near a wall and away from all (kernels' ``split_walls``):
        the CPU variant; once on CUDA."""
        return not self.cuda_variants

    def scratch_array(self, name: str, shape, dtype, *, host: bool = False) -> wp.array:
        """A zeroed buffer kept for the workspace's life under ``name`` (pinned on the host
        with ``host``, for asynchronous read-back)."""
        if name not in self.scratch:
            if host:
                self.scratch[name] = wp.zeros(shape, dtype=dtype, device="cpu", pinned=self.device.is_cuda)
            else:
                self.scratch[name] = wp.zeros(shape, dtype=dtype, device=self.device)
        return self.scratch[name]

    def carried_array(self, name: str, shape, dtype) -> wp.array:
        """A zeroed per-particle array kept under ``name`` in :attr:`carried` (made on first use,
        before anything is captured: a pass's ``prepare``)."""
        if name not in self.carried:
            self.carried[name] = wp.zeros(shape, dtype=dtype, device=self.device)
        return self.carried[name]

    def launch(self, name: str, kernel, inputs: list, dim: int | None = None, block_dim: int = 0) -> None:
        """Launch ``kernel`` for pass ``name`` over ``dim`` threads (default: one per particle);
        with ``block_dim`` > 0 as a tiled launch of blocks of that size covering them."""
        n = self.particle_count if dim is None else dim
        with self.counted(name):
            if block_dim > 0:
                blocks = (n + block_dim - 1) // block_dim
                wp.launch_tiled(kernel, dim=[blocks], inputs=inputs, block_dim=block_dim, device=self.device)
            else:
                wp.launch(kernel, dim=n, inputs=inputs, device=self.device)

    def counted(self, name: str):
        """Count one launch of pass ``name`` (and time it while profiling) around a block."""
        return _Counted(self, name)


class _Counted:
    def __init__(self, ws: Workspace, name: str):
        self.ws, self.name = ws, name

    def __enter__(self):
        self.ws.launch_counts[self.name] += 1
        self.start = None
        if self.ws.pass_seconds is not None:
            wp.synchronize_device(self.ws.device)
            self.start = time.perf_counter()

    def __exit__(self, *exc):
        if self.start is not None:
            wp.synchronize_device(self.ws.device)
            self.ws.pass_seconds[self.name] += time.perf_counter() - self.start
        return False
