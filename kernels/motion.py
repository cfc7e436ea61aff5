"""Prescribed rigid motion of solid samples (warp_erosion/model/sources.py computes the poses).

Each object o at time t has the pose ``x = R_o x0 + b_o`` for its samples' rest positions x0
(where the scene sampled them) and the rigid velocity field ``v(x) = v_o + ω_o × (x - c_o)``,
c_o the pivot's current position; normals turn with R_o. The rest positions and normals are
kept by particle id (the scene's particles have ids 0 … N0-1, and a sample keeps its id),
so the kernel reads them wherever the frame's reordering has moved the sample. Samples that
have detached (now fluid) move freely.
"""

import warp as wp

from .fields import State
from .phase import SOLID

wp.set_module_options({"enable_backward": False})


@wp.struct
class Poses:
    """Per object: whether it moves, and its pose (R, b, v, ω, c) at the time the kernel moves to."""

    moving: wp.array(dtype=wp.int32)
    rotation: wp.array(dtype=wp.mat33)
    offset: wp.array(dtype=wp.vec3)
    velocity: wp.array(dtype=wp.vec3)
    omega: wp.array(dtype=wp.vec3)
    pivot: wp.array(dtype=wp.vec3)


@wp.kernel
def move_solid_samples(
    poses: Poses,
    rest_positions: wp.array(dtype=wp.vec3),
    rest_normals: wp.array(dtype=wp.vec3),
    state: State,
):
    """x = R x0 + b, v = v_o + ω × (x - c), n = R n0 for every attached sample of a moving object."""
    i = wp.tid()
    if state.phase[i] != SOLID:
        return
    o = state.object_id[i]
    if poses.moving[o] == 0:
        return
    j = int(state.ids[i])
    r = poses.rotation[o]
    x = r * rest_positions[j] + poses.offset[o]
    state.positions[i] = x
    state.velocities[i] = poses.velocity[o] + wp.cross(poses.omega[o], x - poses.pivot[o])
    state.normals[i] = r * rest_normals[j]
