"""Neighbour queries through ``wp.HashGrid`` (cell size = support radius h).

A hash-grid query returns every point of the touched cells; the distance test is ours
(../shared/design/PHYSICS.md §8). These kernels serve diagnostics and tests; the physics
kernels run the same query inline.
"""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.kernel
def count_neighbours(
    # Model:
    grid: wp.uint64,
    radius: float,
    # State in:
    positions_in: wp.array(dtype=wp.vec3),
    # Out:
    counts_out: wp.array(dtype=wp.int32),
):
    """Number of points within ``radius`` of each point, itself included."""
    tid = wp.tid()
    i = wp.hash_grid_point_id(grid, tid)
    x = positions_in[i]
    r2 = radius * radius
    n = int(0)
    for j in wp.hash_grid_query(grid, x, radius):
        if wp.length_sq(positions_in[j] - x) < r2:
            n += 1
    counts_out[i] = n


@wp.kernel
def list_neighbours(
    # Model:
    grid: wp.uint64,
    radius: float,
    # State in:
    positions_in: wp.array(dtype=wp.vec3),
    # Out: row i holds the neighbours of i (itself included), padded with -1.
    neighbours_out: wp.array2d(dtype=wp.int32),
    counts_out: wp.array(dtype=wp.int32),
):
    """Fixed-capacity neighbour lists; ``counts_out`` may exceed the row width (truncated)."""
    tid = wp.tid()
    i = wp.hash_grid_point_id(grid, tid)
    x = positions_in[i]
    r2 = radius * radius
    capacity = neighbours_out.shape[1]
    n = int(0)
    for j in wp.hash_grid_query(grid, x, radius):
        if wp.length_sq(positions_in[j] - x) < r2:
            if n < capacity:
                neighbours_out[i, n] = j
            n += 1
    counts_out[i] = n


@wp.kernel
def mark_near(
    # Model: a hash grid over `others`.
    grid: wp.uint64,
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
    for j in wp.hash_grid_query(grid, x, radius):
        if wp.length_sq(others[j] - x) < r2:
            near = 1
    near_out[i] = near
