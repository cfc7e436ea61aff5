"""Particle reordering: gather every particle array into the neighbour grid's cell order.

The grid's sort orders the threads by cell but not the memory, so without this, particles that
are close in space drift apart in the arrays; gathering the arrays into cell order every frame
keeps the loops that read through the sort's index (``grid.order``) on nearby memory.

All arrays move in one launch into a second set and back in another (two launches a frame
instead of two per array: at 17 arrays the host's launch overhead dominated a small scene's
frame), at the price of that second set's memory, 112 bytes a particle.
"""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.struct
class ParticleArrays:
    """Every persistent particle array (``ParticleState.PERSISTENT``, same names), so that one
    launch moves them all."""

    positions: wp.array(dtype=wp.vec3)
    velocities: wp.array(dtype=wp.vec3)
    accelerations: wp.array(dtype=wp.vec3)
    density: wp.array(dtype=float)
    pressure: wp.array(dtype=float)
    mass: wp.array(dtype=float)
    boundary_mass: wp.array(dtype=float)
    phase: wp.array(dtype=wp.int32)
    ids: wp.array(dtype=wp.int64)
    normals: wp.array(dtype=wp.vec3)
    object_id: wp.array(dtype=wp.int32)
    critical_stress: wp.array(dtype=float)
    depth: wp.array(dtype=float)
    exposed: wp.array(dtype=wp.int32)
    remaining: wp.array(dtype=float)
    shear_stress: wp.array(dtype=float)
    fluid_velocity: wp.array(dtype=wp.vec3)


@wp.func
def move_particle(src: ParticleArrays, i: int, dst: ParticleArrays, k: int):
    """Copy particle i of ``src`` into slot k of ``dst``, every array."""
    dst.positions[k] = src.positions[i]
    dst.velocities[k] = src.velocities[i]
    dst.accelerations[k] = src.accelerations[i]
    dst.density[k] = src.density[i]
    dst.pressure[k] = src.pressure[i]
    dst.mass[k] = src.mass[i]
    dst.boundary_mass[k] = src.boundary_mass[i]
    dst.phase[k] = src.phase[i]
    dst.ids[k] = src.ids[i]
    dst.normals[k] = src.normals[i]
    dst.object_id[k] = src.object_id[i]
    dst.critical_stress[k] = src.critical_stress[i]
    dst.depth[k] = src.depth[i]
    dst.exposed[k] = src.exposed[i]
    dst.remaining[k] = src.remaining[i]
    dst.shear_stress[k] = src.shear_stress[i]
    dst.fluid_velocity[k] = src.fluid_velocity[i]


@wp.kernel
def gather_particles(order: wp.array(dtype=wp.int32), src: ParticleArrays, dst: ParticleArrays):
    """dst[k] = src[order[k]] for every array."""
    k = wp.tid()
    move_particle(src, order[k], dst, k)


@wp.kernel
def copy_particles(src: ParticleArrays, dst: ParticleArrays):
    """dst[k] = src[k] for every array."""
    k = wp.tid()
    move_particle(src, k, dst, k)
