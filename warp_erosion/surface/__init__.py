"""Surface meshes of the fluid and of the eroded solids (kernels/surface.py on the device)."""

from .mesher import MAX_NODES, SurfaceMesh, SurfaceMesher, SurfaceOptions, mesh_points

__all__ = ["MAX_NODES", "SurfaceMesh", "SurfaceMesher", "SurfaceOptions", "mesh_points"]
