"""Solid set-up: where each solid sample sits relative to its mesh surface."""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.kernel
def closest_surface(
    mesh: wp.uint64,
    points: wp.array(dtype=wp.vec3),
    max_distance: float,
    # Out:
    depth_out: wp.array(dtype=float),
    normal_out: wp.array(dtype=wp.vec3),
):
    """Distance of each point to the mesh surface and the outward normal of the closest face."""
    i = wp.tid()
    x = points[i]
    q = wp.mesh_query_point_no_sign(mesh, x, max_distance)
    if q.result:
        closest = wp.mesh_eval_position(mesh, q.face, q.u, q.v)
        depth_out[i] = wp.length(closest - x)
        normal_out[i] = wp.mesh_eval_face_normal(mesh, q.face)
    else:
        depth_out[i] = max_distance
        normal_out[i] = wp.vec3(0.0, 1.0, 0.0)


@wp.kernel
def flag_inside_mesh(
    mesh: wp.uint64,
    points: wp.array(dtype=wp.vec3),
    max_distance: float,
    # Out: 1 where the generalised winding number puts the point inside.
    inside_out: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    q = wp.mesh_query_point_sign_winding_number(mesh, points[i], max_distance)
    inside_out[i] = 0
    if q.result and q.sign < 0.0:
        inside_out[i] = 1
