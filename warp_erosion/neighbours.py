"""The neighbour grid: particles sorted by cell, rebuilt every step (kernels/neighbours.py).

A build is one launch, a scan and a sort, with no host synchronisation, so it can be captured in
a CUDA graph: cell keys and particles per cell (atomic counts), their exclusive prefix sum (the
first sorted slot of every cell), and a stable radix sort of (key, particle) pairs over only the
key bits in use (so the order within a cell, and every sum over neighbours, is deterministic).
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from .kernels import neighbours as k_neighbours

CELLS_PER_PARTICLE_LIMIT = 32
"""The grid keeps at most this many cells per particle (plus a few thousand): a domain much
larger than its fluid gets coarser cells rather than an index array that dwarfs the particles."""


def grid_shape(lower, upper, cell_size: float, count: int) -> tuple[float, tuple[int, int, int]]:
    """Cell size and cells per axis for a box: ``cell_size`` or, where that would give more than
    ``CELLS_PER_PARTICLE_LIMIT`` cells per particle, the smallest 1.25^k multiple that does not."""
    extent = np.maximum(np.asarray(upper, np.float64) - np.asarray(lower, np.float64), 0.0)
    limit = CELLS_PER_PARTICLE_LIMIT * max(int(count), 1) + 4096
    size = float(cell_size)
    while True:
        dims = tuple(int(max(1, math.ceil(e / size - 1e-9))) for e in extent)
        if dims[0] * dims[1] * dims[2] <= limit:
            return size, dims
        size *= 1.25


class NeighbourGrid:
    """Cells of ``cell_size`` (or coarser, see :func:`grid_shape`) over the box
    ``lower``–``upper`` for up to ``capacity`` particles.

    Attributes:
        grid: the :class:`~warp_erosion.kernels.neighbours.CellGrid` the kernels take.
        order: ``order[k]`` is the particle in sorted slot k (valid after :meth:`build`).
        cell_size, dims: the cells' edge [m] and their count per axis.
    """

    def __init__(self, lower, upper, cell_size: float, capacity: int, device: wp.DeviceLike = None):
        if not cell_size > 0.0 or not math.isfinite(cell_size):
            raise ValueError(f"cell_size must be a positive number, got {cell_size}")
        self.device = wp.get_device(device)
        self.capacity = int(capacity)
        self.cell_size, self.dims = grid_shape(lower, upper, cell_size, self.capacity)
        self.cell_count = self.dims[0] * self.dims[1] * self.dims[2]
        n2 = max(2 * self.capacity, 2)
        self.keys = wp.zeros(n2, dtype=wp.int32, device=self.device)
        self.values = wp.zeros(n2, dtype=wp.int32, device=self.device)
        self.order = self.values[: self.capacity]  # sorted, the first `capacity` of the values
        self.first = wp.zeros(self.cell_count + 1, dtype=wp.int32, device=self.device)
        self.cell_counts = wp.zeros(self.cell_count + 1, dtype=wp.int32, device=self.device)
        self._key_bits = max(1, int(self.cell_count - 1).bit_length())
        g = k_neighbours.CellGrid()
        g.lower = wp.vec3(*(float(v) for v in lower))
        g.inv_cell_size = 1.0 / self.cell_size
        g.dims = wp.vec3i(*self.dims)
        g.first = self.first
        g.order = self.order
        self.grid = g

    @classmethod
    def around(cls, points: np.ndarray, cell_size: float, device: wp.DeviceLike = None) -> NeighbourGrid:
        """A grid over the bounding box of ``points`` (host array (N, 3)), built."""
        points = np.asarray(points, np.float32).reshape(-1, 3)
        finite = points[np.all(np.isfinite(points), axis=1)]
        lower = finite.min(axis=0) if len(finite) else np.zeros(3)
        upper = finite.max(axis=0) if len(finite) else np.ones(3)
        grid = cls(lower, upper + cell_size, cell_size, len(points), device)
        grid.build(wp.array(points, dtype=wp.vec3, device=grid.device))
        return grid

    def build(self, positions: wp.array, count: int | None = None) -> None:
        """Sort the first ``count`` (default all) of ``positions`` into their cells."""
        n = positions.shape[0] if count is None else int(count)
        self.begin()
        if n:
            wp.launch(
                k_neighbours.assign_cells,
                n,
                [self.grid, positions, self.keys, self.values, self.cell_counts],
                device=self.device,
            )
        self.sort(n)

    def begin(self) -> None:
        """Zero the cell counts, before a kernel assigns the cells (``assign_cells`` or a kernel
        that does it on the way, such as the Verlet position update): it writes ``keys[i]`` (the
        cell of particle i), ``values[i] = i`` and adds 1 to ``cell_counts[key]``."""
        self.cell_counts.zero_()

    def sort(self, count: int) -> None:
        """Finish a build whose first ``count`` cells were assigned since :meth:`begin`."""
        if count > self.capacity:
            raise ValueError(f"{count} points exceed the grid's capacity of {self.capacity}")
        if count:
            wp.utils.radix_sort_pairs(self.keys, self.values, count, 0, self._key_bits)
        # The last count stays 0, so first[cells] = n.
        wp.utils.array_scan(self.cell_counts, self.first, inclusive=False)

    def describe(self) -> str:
        nx, ny, nz = self.dims
        return f"{nx}×{ny}×{nz} cells of {self.cell_size:g} m, particles sorted by cell at each build"
