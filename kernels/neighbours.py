"""Neighbour queries on a cell grid whose particles are sorted by cell.

The grid is a dense block of cubic cells over a box (the domain). A particle's cell is found by
clamping its coordinates into the box, so a particle outside it shares a border cell: the query
stays exact, only slower where many particles have left. Each step the particles are sorted by
the linear cell index ``cx + nx (cy + ny cz)``, particles of one cell in index order (so the
result is deterministic), and ``first[c]`` holds the first sorted slot of cell ``c``
(``first[cells]`` = the particle count). The cells of one x-row are then one run of slots, so a
query visits a few rows of contiguous memory instead of 27 separate cells, and trims each row to
the chord of the query sphere through it (../shared/design/PHYSICS.md §8: the distance test
stays ours).

A query of radius h around ``x``::

    q = cell_query(grid, x, h)
    for cz in range(q.lower[2], q.upper[2] + 1):
        for cy in range(q.lower[1], q.upper[1] + 1):
            slots = query_row(grid, q, cy, cz)
            for k in range(slots[0], slots[1]):
                j = grid.order[k]          # the particle in sorted slot k

Kernels launched over the sorted slots read ``i = grid.order[tid]``, so that neighbouring
threads work on neighbouring particles.
"""

import warp as wp

wp.set_module_options({"enable_backward": False})

HOT_KERNEL_OPTIONS = {"enable_backward": False, "fast_math": True}
"""Module options of the density and force kernels. ``fast_math`` (approximate division and
square root, denormals flushed; CUDA only, the CPU build ignores it) made a 10⁶-particle step
30% faster on an H100 (1.36 → 0.96 ms); NaN still compares false, so the NaN-safe tests hold."""

QUERY_SLACK = wp.constant(0.01)
"""Cells added to a query's reach, so that float32 rounding of a coordinate near a cell face
never drops a neighbour (a hundredth of a cell more candidates)."""


@wp.struct
class CellGrid:
    """A built neighbour grid (see :class:`warp_erosion.neighbours.NeighbourGrid`)."""

    lower: wp.vec3
    """Lower corner of the gridded box [m]."""
    inv_cell_size: float
    """1 / cell size [1/m]."""
    dims: wp.vec3i
    """Cells along x, y, z."""
    first: wp.array(dtype=wp.int32)
    """First sorted slot of each cell; one entry more than cells, the last = particle count."""
    order: wp.array(dtype=wp.int32)
    """The particle in each sorted slot."""


@wp.struct
class CellQuery:
    """The rows of cells a ball can reach (built by :func:`cell_query`)."""

    centre: wp.vec3
    """Centre of the ball in cell units from the grid's lower corner."""
    reach: float
    """Radius of the ball in cells (with the rounding slack)."""
    lower: wp.vec3i
    """First cell reached along each axis."""
    upper: wp.vec3i
    """Last cell reached along each axis."""


@wp.func
def clamp_cell(f: float, count: int) -> int:
    """The cell (0 … count-1) that holds coordinate ``f`` in cell units; NaN gives 0."""
    if not (f >= 1.0):
        return 0
    top = count - 1
    if f >= float(top):
        return top
    return int(f)


@wp.func
def cell_index(grid: CellGrid, x: wp.vec3) -> int:
    """Linear index of the cell that holds ``x``."""
    f = wp.cw_mul(x - grid.lower, wp.vec3(grid.inv_cell_size))
    cx = clamp_cell(f[0], grid.dims[0])
    cy = clamp_cell(f[1], grid.dims[1])
    cz = clamp_cell(f[2], grid.dims[2])
    return cx + grid.dims[0] * (cy + grid.dims[1] * cz)


@wp.func
def cell_query(grid: CellGrid, x: wp.vec3, radius: float) -> CellQuery:
    """The rows of cells that hold every particle within ``radius`` of ``x``."""
    q = CellQuery()
    q.centre = (x - grid.lower) * grid.inv_cell_size
    q.reach = radius * grid.inv_cell_size + QUERY_SLACK
    q.lower = wp.vec3i(
        clamp_cell(q.centre[0] - q.reach, grid.dims[0]),
        clamp_cell(q.centre[1] - q.reach, grid.dims[1]),
        clamp_cell(q.centre[2] - q.reach, grid.dims[2]),
    )
    q.upper = wp.vec3i(
        clamp_cell(q.centre[0] + q.reach, grid.dims[0]),
        clamp_cell(q.centre[1] + q.reach, grid.dims[1]),
        clamp_cell(q.centre[2] + q.reach, grid.dims[2]),
    )
    return q


@wp.func
def gap_to_cell(f: float, cell: int, count: int) -> float:
    """Distance in cells from coordinate ``f`` to the slab of ``cell`` (border cells extend
    to infinity, since clamping puts everything beyond the box in them)."""
    gap = float(0.0)
    if cell > 0 and f < float(cell):
        gap = float(cell) - f
    if cell < count - 1 and f > float(cell + 1):
        gap = f - float(cell + 1)
    return gap


@wp.func
def query_row(grid: CellGrid, q: CellQuery, cy: int, cz: int) -> wp.vec2i:
    """Sorted slots [start, end) of the cells of row (cy, cz) that a query's ball reaches."""
    gy = gap_to_cell(q.centre[1], cy, grid.dims[1])
    gz = gap_to_cell(q.centre[2], cz, grid.dims[2])
    chord2 = q.reach * q.reach - gy * gy - gz * gz
    if not (chord2 >= 0.0):
        return wp.vec2i(0, 0)
    half_chord = wp.sqrt(chord2)
    base = grid.dims[0] * (cy + grid.dims[1] * cz)
    start = base + clamp_cell(q.centre[0] - half_chord, grid.dims[0])
    end = base + clamp_cell(q.centre[0] + half_chord, grid.dims[0]) + 1
    return wp.vec2i(grid.first[start], grid.first[end])


# --------------------------------------------------------------------------------------------------
# Building the grid
# --------------------------------------------------------------------------------------------------


@wp.func
def assign_cell(
    grid: CellGrid,
    i: int,
    x: wp.vec3,
    keys_out: wp.array(dtype=wp.int32),
    ranks_out: wp.array(dtype=wp.int32),
    cell_counts: wp.array(dtype=wp.int32),
):
    """Enter particle i at ``x`` for the sort: its cell as key, one more in that cell, and the
    count before it as the particle's rank among the cell's arrivals (in no particular order)."""
    c = cell_index(grid, x)
    keys_out[i] = c
    ranks_out[i] = wp.atomic_add(cell_counts, c, 1)


@wp.kernel
def assign_cells(
    grid: CellGrid,
    positions_in: wp.array(dtype=wp.vec3),
    # Out: each particle's cell and its arrival rank in the cell.
    keys_out: wp.array(dtype=wp.int32),
    ranks_out: wp.array(dtype=wp.int32),
    # In/out: particles per cell (zeroed before), whose exclusive prefix sum is `first`.
    cell_counts: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    assign_cell(grid, i, positions_in[i], keys_out, ranks_out, cell_counts)


@wp.kernel
def scatter_to_cells(
    first: wp.array(dtype=wp.int32),
    keys_in: wp.array(dtype=wp.int32),
    ranks_in: wp.array(dtype=wp.int32),
    # Out: the particles grouped by cell, in arrival order within a cell.
    arrivals_out: wp.array(dtype=wp.int32),
):
    """Counting sort, first half: each particle to its cell's run of slots."""
    i = wp.tid()
    arrivals_out[first[keys_in[i]] + ranks_in[i]] = i


@wp.kernel
def order_within_cells(
    first: wp.array(dtype=wp.int32),
    keys_in: wp.array(dtype=wp.int32),
    arrivals_in: wp.array(dtype=wp.int32),
    # Out: the particles grouped by cell, in index order within a cell.
    order_out: wp.array(dtype=wp.int32),
):
    """Counting sort, second half: atomics hand out arrival ranks in whatever order threads run,
    so each particle takes the slot of its rank by index among its cell's particles instead (a
    pass over its own cell: a few particles, not a sort). The order is then that of a stable
    sort by cell, on every device and every run. Where many particles crowd one cell (outside
    the box, clamped into a border cell) the pass costs that cell's count per particle, as every
    neighbour query there already does."""
    i = arrivals_in[wp.tid()]
    c = keys_in[i]
    start = first[c]
    rank = int(0)
    for k in range(start, first[c + 1]):
        if arrivals_in[k] < i:
            rank += 1
    order_out[start + rank] = i


# --------------------------------------------------------------------------------------------------
# Queries for diagnostics, tests and scene assembly
# --------------------------------------------------------------------------------------------------


@wp.kernel
def count_neighbours(
    grid: CellGrid,
    radius: float,
    positions_in: wp.array(dtype=wp.vec3),
    counts_out: wp.array(dtype=wp.int32),
):
    """Number of points within ``radius`` of each point, itself included."""
    i = grid.order[wp.tid()]
    x = positions_in[i]
    r2 = radius * radius
    n = int(0)
    q = cell_query(grid, x, radius)
    for cz in range(q.lower[2], q.upper[2] + 1):
        for cy in range(q.lower[1], q.upper[1] + 1):
            slots = query_row(grid, q, cy, cz)
            for k in range(slots[0], slots[1]):
                if wp.length_sq(positions_in[grid.order[k]] - x) < r2:
                    n += 1
    counts_out[i] = n


@wp.kernel
def list_neighbours(
    grid: CellGrid,
    radius: float,
    positions_in: wp.array(dtype=wp.vec3),
    # Out: row i holds the neighbours of i (itself included), padded with -1.
    neighbours_out: wp.array2d(dtype=wp.int32),
    counts_out: wp.array(dtype=wp.int32),
):
    """Fixed-capacity neighbour lists; ``counts_out`` may exceed the row width (truncated)."""
    i = grid.order[wp.tid()]
    x = positions_in[i]
    r2 = radius * radius
    capacity = neighbours_out.shape[1]
    n = int(0)
    q = cell_query(grid, x, radius)
    for cz in range(q.lower[2], q.upper[2] + 1):
        for cy in range(q.lower[1], q.upper[1] + 1):
            slots = query_row(grid, q, cy, cz)
            for k in range(slots[0], slots[1]):
                j = grid.order[k]
                if wp.length_sq(positions_in[j] - x) < r2:
                    if n < capacity:
                        neighbours_out[i, n] = j
                    n += 1
    counts_out[i] = n


@wp.kernel
def mark_near(
    # Model: a grid over `others`.
    grid: CellGrid,
    radius: float,
    others: wp.array(dtype=wp.vec3),
    # In:
    points: wp.array(dtype=wp.vec3),
    # Out: 1 where some point of `others` lies within `radius`.
    near_out: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    x = points[i]
    r2 = radius * radius
    near = int(0)
    q = cell_query(grid, x, radius)
    for cz in range(q.lower[2], q.upper[2] + 1):
        for cy in range(q.lower[1], q.upper[1] + 1):
            slots = query_row(grid, q, cy, cz)
            for k in range(slots[0], slots[1]):
                if wp.length_sq(others[grid.order[k]] - x) < r2:
                    near = 1
    near_out[i] = near
