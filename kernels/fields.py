"""The per-particle fields, declared once.

:data:`FIELDS` is the one list of what a particle carries. From it come the device struct
:class:`State` that kernels take (one argument instead of a dozen arrays), the host
:class:`~warp_erosion.model.state.ParticleState` that allocates the arrays, the persistent set
that checkpoints save and reordering gathers, and the reorder kernels below.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import warp as wp

wp.set_module_options({"enable_backward": False})


@dataclass(frozen=True)
class Field:
    """One per-particle array.

    ``init``: how a new state fills it: ``"particles"`` from the ParticleSet attribute of the
    same name, ``"zeros"``, ``"ones"``, or ``"ids"`` (0 … N-1). ``persistent``: it carries
    state from one step to the next (scratch fields are rewritten before they are read).
    ``needed_for``, ``absent``: see the attributes.
    """

    name: str
    dtype: Any
    persistent: bool
    init: str
    doc: str
    needed_for: str = ""
    """A field only some scenes use: the use without which it is allocated empty (length 0;
    see :func:`~warp_erosion.passes.registry.field_uses`): ``"solids"`` for the solid samples'
    own fields in a scene with no solid sample, ``"xsph"`` and ``"velocity_update"`` for
    scratch fields. A kernel reads or writes such a field only where its use is compiled in
    (``wp.static`` of a feature flag) or for a particle of the phase that has it (a solid
    sample), so an empty one is never indexed."""
    absent: float = 0.0
    """The value every particle holds in a persistent field allocated empty: what a fluid
    particle or an inactive slot holds in a solid-only field (``object_id`` -1, ``remaining``
    1, else 0). Host copies (``ParticleState.numpy``), outputs and state digests read it."""


SOLIDS = "solids"
"""The use of the solid samples' own fields (``Field.needed_for``): a scene with a solid sample."""

FIELDS: tuple[Field, ...] = (
    Field("positions", wp.vec3, True, "particles", "[m]"),
    Field("velocities", wp.vec3, True, "particles", "[m/s]"),
    Field("accelerations", wp.vec3, True, "zeros", "[m/s²] a at the current positions (Verlet's a)"),
    Field("density", float, True, "zeros", "[kg/m³] SPH density (fluid only; 0 elsewhere)"),
    Field("pressure", float, True, "zeros", "[Pa] (fluid only)"),
    Field("mass", float, True, "particles", "[kg] fluid: particle mass; solid: the mass it carries away"),
    Field(
        "boundary_mass",
        float,
        True,
        "zeros",
        "[kg] Akinci Ψ_b = ρ0 V_b of solid samples, 0 for fluid",
        SOLIDS,
    ),
    Field("phase", wp.int32, True, "particles", "kernels.phase.Phase"),
    Field("ids", wp.int64, True, "ids", "stable per particle for the whole run (USD ids)"),
    Field("normals", wp.vec3, True, "particles", "unit surface normals of solid samples", SOLIDS),
    Field("object_id", wp.int32, True, "particles", "solid object of each sample, -1 for fluid", SOLIDS, -1),
    Field("critical_stress", float, True, "particles", "[Pa] erosion threshold τ_c of each sample", SOLIDS),
    Field(
        "depth", float, True, "particles", "[m] depth of each solid sample below its mesh's surface", SOLIDS
    ),
    Field(
        "exposed",
        wp.int32,
        True,
        "zeros",
        "1 for samples of erodible solids at the current surface (they erode)",
        SOLIDS,
    ),
    Field("remaining", float, True, "ones", "fraction of each solid sample not yet eroded", SOLIDS, 1.0),
    Field("shear_stress", float, True, "zeros", "[Pa] last wall shear stress τ at each solid sample", SOLIDS),
    Field(
        "fluid_velocity", wp.vec3, True, "zeros", "[m/s] Shepard fluid velocity at each solid sample", SOLIDS
    ),
    Field(
        "accelerations_new",
        wp.vec3,
        False,
        "zeros",
        "[m/s²] scratch: a' at the new positions",
        "velocity_update",
    ),
    Field("xsph_velocity", wp.vec3, False, "zeros", "[m/s] scratch: XSPH velocity correction", "xsph"),
)

PERSISTENT: tuple[str, ...] = tuple(f.name for f in FIELDS if f.persistent)
"""The fields a checkpoint saves and reordering gathers."""

SOLID_ONLY: tuple[str, ...] = tuple(f.name for f in FIELDS if f.needed_for == SOLIDS)
"""The solid samples' own fields (52 B a particle), allocated empty in a scene without solid
samples."""


def _state_struct():
    namespace = {
        "__annotations__": {f.name: wp.array(dtype=f.dtype) for f in FIELDS},
        "__module__": __name__,
        "__qualname__": "State",
        "__doc__": "Every per-particle array of :data:`FIELDS`, by name, for kernels to take as one argument.",
    }
    return wp.struct(type("State", (), namespace))


State = _state_struct()


@wp.kernel
def gather_field(order: wp.array(dtype=wp.int32), src: wp.array(dtype=Any), dst: wp.array(dtype=Any)):
    """dst[k] = src[order[k]]: one field into the neighbour grid's cell order."""
    k = wp.tid()
    dst[k] = src[order[k]]
