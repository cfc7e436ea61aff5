"""Kernel-gradient correction: Bonet & Lok 1999 ("Variational and momentum preservation aspects
of smooth particle hydrodynamic formulations", CMAME 180, §2.3, eq. 26–28).

The corrected gradient is ``∇̃W_ij = L_i ∇W_ij`` with

    L_i = (Σ_j V_j ∇W_ij ⊗ (x_j - x_i))⁻¹,      V_j = m_j/ρ_j  (Ψ_b/ρ0 for a solid sample),

so that ``Σ_j V_j (f_j - f_i) ∇̃W_ij = ∇f`` holds exactly for every linear field f. On a full
lattice at h = 2 spacings the spiky gradient's moment is 0.947 (L = 1.056 I, docs/accuracy.md):
uncorrected, the discrete pressure gradient is that much too weak and a column needs that much
more pressure to carry its weight. The sum runs over the neighbours the force kernel sees: fluid
(j = i adds nothing), their wall images and solid samples with theirs.

Where the sum is nearly singular (a particle with few neighbours, a thin sheet) its inverse would
amplify noise; there ``L = I`` (no correction): when ``det M < DET_FLOOR`` or M is not
positive on the diagonal.
"""

import functools

import warp as wp

from .boundary import near_wall_mask, near_wall_planes, wall_image_loop, wall_mode
from .model import Model, Packed
from .neighbours import CellGrid, listed_loop
from .phase import FLUID, SOLID
from .smoothing import grad_w_spiky

wp.set_module_options({"enable_backward": False})

DET_FLOOR = wp.constant(0.05)
"""det M below which L = I. On a lattice at h = 2 spacings (V = s³) det M is 0.87 inside, 0.31 in
the top layer of a flat free surface, 0.11 on an edge and 0.036 at a corner (left uncorrected)."""


@wp.struct
class CorrectionQuery:
    x: wp.vec3
    h: float
    h2: float
    slot: int
    rest_density: float
    wall_mask: int
    wall_loop_end: int
    planes: wp.vec3


@wp.func
def moment(r: wp.vec3, h: float, volume: float) -> wp.mat33:
    """One neighbour's part of M: ``V ∇W(r) ⊗ (-r)``, r = x_i - x_j."""
    return wp.outer(volume * grad_w_spiky(r, h), -r)


@wp.func
def image_moment(volume: float, q: CorrectionQuery, image: wp.vec3, m: int, acc: wp.mat33) -> wp.mat33:
    r = q.x - image
    if not (wp.dot(r, r) < q.h2):
        return acc
    return acc + moment(r, q.h, volume)


@functools.cache
def correction_term(with_solids: bool, with_walls: bool):
    """The pair term of M: fluid neighbours and their wall images (i's own included), solid
    samples and theirs, as the force kernel sums them."""

    @wp.func
    def term(packed: Packed, q: CorrectionQuery, j: int, acc: wp.mat33) -> wp.mat33:
        n4 = packed.points[j]
        x_j = wp.vec3(n4[0], n4[1], n4[2])
        r = q.x - x_j
        if not (wp.dot(r, r) < q.h2):
            return acc
        out = acc
        phase_j = int(packed.motion[j][3])
        volume = float(0.0)
        first = int(1)
        if phase_j == FLUID:
            volume = n4[3] / packed.terms[j][1]
            if j != q.slot:
                out += moment(r, q.h, volume)
        elif wp.static(with_solids):
            if phase_j == SOLID:
                volume = n4[3] / q.rest_density
                first = 0
        if wp.static(with_walls):
            if volume > 0.0:
                out = wp.static(wall_image_loop(image_moment))(
                    x_j, q.wall_mask, q.planes, first, q.wall_loop_end, volume, q, out
                )
        else:
            if first == 0:
                out += moment(r, q.h, volume)
        return out

    return term


@functools.cache
def correction_kernel(with_solids: bool, walls: str = "none"):
    """Kernel writing L_i (slot order) of every fluid slot, identity elsewhere."""
    with_walls, floor_only_flag = wall_mode(walls)
    floor_only = 1 if floor_only_flag else 0
    loop = listed_loop(correction_term(with_solids, with_walls))

    @wp.kernel(module="unique")
    def compute_gradient_correction(
        model: Model, grid: CellGrid, packed: Packed, correction_out: wp.array(dtype=wp.mat33)
    ):
        k = wp.tid()
        if int(packed.motion[k][3]) != FLUID:
            correction_out[k] = wp.identity(n=3, dtype=float)
            return
        p4 = packed.points[k]
        q = CorrectionQuery()
        q.x = wp.vec3(p4[0], p4[1], p4[2])
        q.h = model.smoothing_length
        q.h2 = q.h * q.h
        q.slot = k
        q.rest_density = model.rest_density
        q.wall_mask = int(0)
        q.planes = wp.vec3(0.0)
        if wp.static(with_walls):
            q.wall_mask = near_wall_mask(q.x, model.lower, model.upper, q.h, floor_only)
            q.planes = near_wall_planes(q.x, model.lower, model.upper, floor_only)
        q.wall_loop_end = int(1)
        if q.wall_mask != 0:
            q.wall_loop_end = 8
        m = wp.static(loop)(
            grid, q.x, q.h, packed.neighbours, packed.neighbour_count[k], k, packed, q, wp.mat33(0.0)
        )
        det = wp.determinant(m)
        if det >= DET_FLOOR and m[0, 0] > 0.0 and m[1, 1] > 0.0 and m[2, 2] > 0.0:
            correction_out[k] = wp.inverse(m)
        else:
            correction_out[k] = wp.identity(n=3, dtype=float)

    return compute_gradient_correction
