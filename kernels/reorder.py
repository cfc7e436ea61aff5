"""Particle reordering: gather every particle array into the neighbour grid's cell order.

The grid's sort orders the threads by cell but not the memory, so without this, particles that
are close in space drift apart in the arrays; gathering the arrays into cell order every frame
keeps the loops that read through the sort's index (``grid.order``) on nearby memory.
"""

import warp as wp

wp.set_module_options({"enable_backward": False})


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
