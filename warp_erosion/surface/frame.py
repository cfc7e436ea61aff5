"""A simulation's surface meshes: which sets it meshes, when, and the one copy per frame.

The sets: ``"fluid"`` is every fluid particle (eroded samples included once detached);
``"solid"`` is one set per ``[[solid]]`` object, its attached samples weighted by
``remaining``, so that its mesh shrinks as it erodes and loses a sample's share when the sample
detaches. Each set is meshed at its own particle spacing (the fluid's, or the solid's).

When: with ``[output].surface_meshes`` set, the ``surface_meshes`` pass (passes/surface.py)
meshes the scene's sets at the end of every frame, where the writers read them (the USD cache,
surfaces/*.obj); :func:`meshes_of` (``Simulation.surface_meshes()``) hands out that frame's
meshes, or meshes the current state on demand (frame 0 before any frame ends, after a restore,
after :meth:`Simulation.step`, or for sets the scene does not mesh). Both paths count as
launches of ``surface_meshes``.
"""

from __future__ import annotations

from collections.abc import Sequence

from ..kernels import surface as k_surface
from .mesher import SurfaceMesh, SurfaceMesher, SurfaceOptions

__all__ = ["KINDS", "Surfaces", "meshes_of", "surface_sets"]

KINDS = ("fluid", "solid")
"""What ``[output].surface_meshes`` may list."""


def surface_sets(scene, kinds: Sequence[str]) -> list[tuple[str, int, int, float]]:
    """(mesh name, kind code, object index, spacing [m]) of every set ``kinds`` asks for: the
    fluid is named "fluid", a solid object by its name ("<name> (solid)" if that is "fluid")."""
    for kind in kinds:
        if kind not in KINDS:
            raise ValueError(f"surface kind {kind!r}: expected one of {', '.join(KINDS)}")
    fluid_spacing = scene.config.fluid.spacing
    sets = []
    if "fluid" in kinds:
        sets.append(("fluid", k_surface.KIND_FLUID, -1, fluid_spacing))
    if "solid" in kinds:
        for k, obj in enumerate(scene.solids):
            name = obj.name if obj.name != "fluid" else "fluid (solid)"
            sets.append((name, k_surface.KIND_SOLID, k, obj.config.spacing or fluid_spacing))
    return sets


class Surfaces:
    """The mesher of one simulation's workspace and the meshes of the last frame it meshed."""

    def __init__(self, ws):
        self.options = SurfaceOptions.of(ws.config.output)
        spacings = [s for *_, s in surface_sets(ws.scene, KINDS)]
        domain = ws.config.domain
        cell = self.options.radius * max(spacings)
        self.mesher = SurfaceMesher(ws.device, ws.particle_count, domain.lower, domain.upper, cell)
        self.clock: tuple | None = None
        self.meshes: dict[str, SurfaceMesh] = {}

    def update(self, ws, kinds: Sequence[str], clock) -> dict[str, SurfaceMesh]:
        """Mesh the sets of ``kinds`` in the current state; remembered under ``clock``."""
        state = ws.state
        with ws.counted("surface_meshes"):
            meshes = {}
            if ws.particle_count:
                self.mesher.build(state.positions)
            for name, kind, index, spacing in surface_sets(ws.scene, kinds):
                if ws.particle_count == 0:
                    meshes[name] = self.mesher.empty(name, self.options.cell * spacing, index)
                    continue
                meshes[name] = self.mesher.mesh(
                    name, kind, index, spacing, self.options, state.phase, state.object_id, state.remaining
                )
        self.clock, self.kinds, self.meshes = clock, tuple(kinds), meshes
        return meshes


def surfaces_of(ws) -> Surfaces:
    if ws.surfaces is None:
        ws.surfaces = Surfaces(ws)
    return ws.surfaces


def run_pass(ws) -> None:
    """The ``surface_meshes`` pass: the scene's sets, at the end of the frame ``ws.clock``."""
    surfaces_of(ws).update(ws, ws.config.output.surface_meshes, ws.clock)


def meshes_of(sim, kinds: Sequence[str] | None = None) -> dict[str, SurfaceMesh]:
    """The surface meshes of ``sim``'s current state (see the module notes): ``kinds`` (default
    the scene's ``[output].surface_meshes``, or both kinds where it lists none) → name → mesh."""
    if kinds is None:
        kinds = sim.config.output.surface_meshes or KINDS
    kinds = tuple(kinds)
    ws = sim.workspace
    surfaces = surfaces_of(ws)
    clock = (sim.frame, sim.step_count)
    if surfaces.clock == clock and set(kinds) <= set(surfaces.kinds):
        names = {name for name, *_ in surface_sets(sim.scene, kinds)}
        return {name: m for name, m in surfaces.meshes.items() if name in names}
    return dict(surfaces.update(ws, kinds, clock))
