"""The neighbour grid: particles sorted by cell, rebuilt every step (kernels/neighbours.py).

A build is a counting sort with no host synchronisation, so it can be captured in a CUDA graph:
one launch finds each particle's cell and counts the particles per cell (atomics, whose return
values rank the particles within a cell), an exclusive prefix sum of the counts gives every
cell's first sorted slot, and two launches place the particles: by cell and arrival rank, then
by index within the cell, so that the order, and every sum over neighbours, is deterministic.
It replaced a radix sort of (cell, particle) pairs: on an H100 at 62,500 particles and 10⁶
cells CUB's five radix passes took 40 µs of a 94 µs step, the two placing passes take 4.3 µs.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from .kernels import neighbours as k_neighbours
from .kernels.phase import Phase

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

    ``periodic`` flags the axes (x, y, z) along which the box repeats: queries then see the
    periodic images of the particles (kernels/periodic.py, :func:`periodic_grid_loop`), and
    the positions must lie in the box (the position kernel wraps them).

    Attributes:
        grid: the :class:`~warp_erosion.kernels.neighbours.CellGrid` the kernels take.
        order: ``order[k]`` is the particle in sorted slot k (valid after :meth:`build`).
        cell_size, dims: the cells' edge [m] and their count per axis.
        spare: a byte buffer free between builds (see ``__init__``).
    """

    SPARE_BYTES = 12
    """Bytes a particle of the sort's working arrays (three int32), free between builds."""

    def __init__(
        self,
        lower,
        upper,
        cell_size: float,
        capacity: int,
        device: wp.DeviceLike = None,
        periodic: tuple[bool, bool, bool] = k_neighbours.NOT_PERIODIC,
    ):
        if not cell_size > 0.0 or not math.isfinite(cell_size):
            raise ValueError(f"cell_size must be a positive number, got {cell_size}")
        self.periodic = tuple(bool(p) for p in periodic)
        self.device = wp.get_device(device)
        self.capacity = int(capacity)
        self.cell_size, self.dims = grid_shape(lower, upper, cell_size, self.capacity)
        self.cell_count = self.dims[0] * self.dims[1] * self.dims[2]
        n = max(self.capacity, 1)
        self.spare = wp.zeros(self.SPARE_BYTES * n, dtype=wp.uint8, device=self.device)
        """The sort's working arrays as one byte buffer (keys, arrival ranks, arrivals:
        :attr:`SPARE_BYTES` a particle). Nothing in it is needed between the end of a build
        (:meth:`sort`) and the next :meth:`begin`, so a caller may use it there as scratch:
        the frame reorder gathers each field into it."""
        keys, ranks, arrivals = (
            wp.array(ptr=self.spare.ptr + 4 * n * k, dtype=wp.int32, shape=n, device=self.device)
            for k in range(3)
        )
        self.keys, self.ranks, self._arrivals = keys, ranks, arrivals
        self.order = wp.zeros(n, dtype=wp.int32, device=self.device)
        self.first = wp.zeros(self.cell_count + 1, dtype=wp.int32, device=self.device)
        self.cell_counts = self.first
        """The same array as :attr:`first`: between :meth:`begin` and :meth:`sort` it counts the
        particles of each cell, and the sort's exclusive prefix sum turns it into the first slots
        in place (one int32 a cell, where a separate count array took two)."""
        g = k_neighbours.CellGrid()
        g.lower = wp.vec3(*(float(v) for v in lower))
        g.inv_cell_size = 1.0 / self.cell_size
        g.dims = wp.vec3i(*self.dims)
        g.first = self.first
        g.order = self.order
        extent = np.subtract(np.asarray(upper, np.float64), np.asarray(lower, np.float64))
        g.period = wp.vec3(*(float(e) if p else 0.0 for e, p in zip(extent, self.periodic, strict=True)))
        self.grid = g
        self.parking = False
        """Inactive slots are parked in a cell of their own (past the last) that no query visits:
        builds take the phases, and the position kernel parks them (features.parking)."""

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

    def build(self, positions: wp.array, count: int | None = None, phase: wp.array | None = None) -> None:
        """Sort the first ``count`` (default all) of ``positions`` into their cells; with
        ``phase`` (and :attr:`parking`) the inactive slots go to the parking cell."""
        n = positions.shape[0] if count is None else int(count)
        self.begin()
        if n and phase is not None and self.parking:
            wp.launch(
                k_neighbours.assign_cells_parked,
                n,
                [self.grid, positions, phase, int(Phase.INACTIVE), self.keys, self.ranks, self.cell_counts],
                device=self.device,
            )
        elif n:
            wp.launch(
                k_neighbours.assign_cells,
                n,
                [self.grid, positions, self.keys, self.ranks, self.cell_counts],
                device=self.device,
            )
        self.sort(n)

    def begin(self) -> None:
        """Zero the cell counts, before a kernel assigns the cells (``assign_cells`` or a kernel
        that does it on the way, such as the Verlet position update): it writes ``keys[i]`` (the
        cell of particle i) and ``ranks[i]`` (what ``wp.atomic_add(cell_counts, keys[i], 1)``
        returned)."""
        self.cell_counts.zero_()

    def sort(self, count: int) -> None:
        """Finish a build whose first ``count`` particles were assigned their cells since :meth:`begin`."""
        if count > self.capacity:
            raise ValueError(f"{count} points exceed the grid's capacity of {self.capacity}")
        # In place (CUB's scan and Warp's CPU loop allow it); the last count, the parking cell's,
        # is left out of the exclusive sum, so first[cells] = the particles outside it.
        wp.utils.array_scan(self.first, self.first, inclusive=False)
        if count:
            wp.launch(
                k_neighbours.scatter_to_cells,
                count,
                [self.first, self.keys, self.ranks, self._arrivals],
                device=self.device,
            )
            wp.launch(
                k_neighbours.order_within_cells_parked if self.parking else k_neighbours.order_within_cells,
                count,
                [self.first, self.keys, self._arrivals, self.order],
                device=self.device,
            )

    def describe(self) -> str:
        nx, ny, nz = self.dims
        text = f"{nx}×{ny}×{nz} cells of {self.cell_size:g} m, particles sorted by cell at each build"
        if any(self.periodic):
            text += ", periodic along " + ", ".join(a for a, p in zip("xyz", self.periodic, strict=True) if p)
        return text

    def count_within(self, positions: wp.array, radius: float) -> wp.array:
        """How many of ``positions`` lie within ``radius`` of each of them, itself included
        (int32, one per point). A diagnostic (the benchmark's neighbour counts), not a pass of
        the step: ``positions`` must be the points this grid was last built from, and any
        ``radius`` works (the query covers as many cells as it needs)."""
        n = positions.shape[0]
        counts = wp.zeros(n, dtype=wp.int32, device=self.device)
        if n:
            wp.launch(
                k_neighbours.count_neighbours_kernel(self.periodic),
                n,
                [self.grid, float(radius), positions, counts],
                device=self.device,
            )
        return counts
