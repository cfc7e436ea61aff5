"""Particle reordering: gather every particle array into hash-grid cell order.

``wp.hash_grid_point_id`` orders the threads by cell but not the memory, so neighbours that are
close in space stay scattered in the arrays; gathering the arrays into cell order every frame
makes the neighbour loops read memory that is close together.
"""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.kernel
def cell_order(grid: wp.uint64, order_out: wp.array(dtype=wp.int32)):
    """order_out[k] = the particle that comes k-th in cell order."""
    tid = wp.tid()
    order_out[tid] = wp.hash_grid_point_id(grid, tid)


@wp.kernel
def gather_vec3(order: wp.array(dtype=wp.int32), src: wp.array(dtype=wp.vec3), dst: wp.array(dtype=wp.vec3)):
    k = wp.tid()
    dst[k] = src[order[k]]


@wp.kernel
def gather_float(order: wp.array(dtype=wp.int32), src: wp.array(dtype=float), dst: wp.array(dtype=float)):
    k = wp.tid()
    dst[k] = src[order[k]]


@wp.kernel
def gather_int32(
    order: wp.array(dtype=wp.int32), src: wp.array(dtype=wp.int32), dst: wp.array(dtype=wp.int32)
):
    k = wp.tid()
    dst[k] = src[order[k]]


@wp.kernel
def gather_int64(
    order: wp.array(dtype=wp.int32), src: wp.array(dtype=wp.int64), dst: wp.array(dtype=wp.int64)
):
    k = wp.tid()
    dst[k] = src[order[k]]
