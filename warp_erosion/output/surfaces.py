"""Each frame's surface meshes as files: ``surfaces/<name>_<frame>.obj`` (or ``.ply``), one per
mesh of ``Simulation.surface_meshes()`` (``[output].surface_files``)."""

from __future__ import annotations

import io
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .base import atomic_write

if TYPE_CHECKING:
    from ..solver import Simulation

__all__ = ["SurfaceFileWriter", "write_mesh_obj", "write_mesh_ply"]

FORMATS = ("obj", "ply")


def write_mesh_obj(f, vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray | None = None) -> None:
    """Wavefront OBJ text: ``v``, ``vn`` per vertex, ``f a//a b//b c//c`` (1-based) per triangle."""
    out = io.StringIO()
    np.savetxt(out, np.asarray(vertices, np.float64), fmt="v %.7g %.7g %.7g")
    if normals is not None and len(normals):
        np.savetxt(out, np.asarray(normals, np.float64), fmt="vn %.5g %.5g %.5g")
        np.savetxt(out, np.repeat(np.asarray(faces, np.int64) + 1, 2, axis=1), fmt="f %d//%d %d//%d %d//%d")
    else:
        np.savetxt(out, np.asarray(faces, np.int64) + 1, fmt="f %d %d %d")
    f.write(out.getvalue().encode())


def write_mesh_ply(f, vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray | None = None) -> None:
    """Binary little-endian PLY: float x y z (nx ny nz) per vertex, uchar-counted int indices."""
    has_normals = normals is not None and len(normals) == len(vertices)
    props = "".join(
        f"property float {c}\n" for c in ("x", "y", "z") + (("nx", "ny", "nz") if has_normals else ())
    )
    header = (
        f"ply\nformat binary_little_endian 1.0\nelement vertex {len(vertices)}\n{props}"
        f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    f.write(header.encode("ascii"))
    columns = [np.asarray(vertices, "<f4")] + ([np.asarray(normals, "<f4")] if has_normals else [])
    f.write(np.ascontiguousarray(np.hstack(columns)).tobytes())
    rows = np.zeros(len(faces), dtype=[("n", "u1"), ("i", "<i4", 3)])
    rows["n"], rows["i"] = 3, faces
    f.write(rows.tobytes())


class SurfaceFileWriter:
    """Writes ``<directory>/<mesh name>_<frame:05d>.<format>`` for every surface mesh of every
    frame (the initial frame at :meth:`start`, unless resuming)."""

    def __init__(self, directory: str | Path, file_format: str, *, resume: bool = False):
        if file_format not in FORMATS:
            raise ValueError(f"surface file format {file_format!r}: expected one of {', '.join(FORMATS)}")
        self.directory = Path(directory)
        self.format = file_format
        self.resume = resume
        self.files: list[Path] = []

    def start(self, sim: Simulation) -> None:
        if not self.resume:
            self.write(sim)

    def write(self, sim: Simulation) -> None:
        write = write_mesh_obj if self.format == "obj" else write_mesh_ply
        for name, mesh in sim.surface_meshes().items():
            path = self.directory / f"{name}_{sim.frame:05d}.{self.format}"
            atomic_write(path, lambda f, m=mesh: write(f, m.vertices, m.faces, m.normals))
            self.files.append(path)

    def close(self) -> None:
        pass
