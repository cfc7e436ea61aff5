"""DFSPH's constant-density prediction at walls against a float64 NumPy evaluation: the wall
images of every neighbour, a particle's own images where the position update puts it, and the
velocities that position update realises (a particle stopped on the inset plane moves only to
it: kernels/dfsph_wall.py, issue 18)."""

from __future__ import annotations

import copy
import itertools

import numpy as np
import pytest
import warp as wp

from warp_erosion.config import load_scene_config
from warp_erosion.model import FLUID, ParticleSet
from warp_erosion.scene import Scene
from warp_erosion.solver import Simulation

try:
    from . import reference_dfsph as ref
except ImportError:  # pragma: no cover - depends on how pytest imports the file
    import reference_dfsph as ref

SPACING = 0.05
SCENE = {
    "simulation": {"fps": 50, "time_step": 0.002},
    "domain": {"lower": [-1.0, -1.0, -1.0], "upper": [1.0, 1.0, 1.0], "walls": "box", "restitution": 0.0},
    "fluid": {
        "solver": "dfsph",
        "spacing": SPACING,
        "viscosity": 0.05,
        "block": [{"lower": [0.0, 0.0, 0.0], "upper": [0.1, 0.1, 0.1]}],
    },
}


def _images(x: np.ndarray, near: np.ndarray, planes: np.ndarray):
    """(m, image, reflection) of ``x`` across every combination of the walls in ``near``."""
    for m in range(8):
        axes = [a for a in range(3) if (m >> a) & 1]
        if all(near[a] for a in axes):
            image, flip = x.copy(), np.ones(3)
            for a in axes:
                image[a], flip[a] = 2.0 * planes[a] - x[a], -1.0
            yield m, image, flip


def _walls(x, lower, upper, h):
    return (x - lower < h) | (upper - x < h), np.where(upper - x < x - lower, upper, lower)


def _own_density(x, lower, upper, h) -> float:
    """Σ_m W(x − x^m) over a particle's own images (m ≥ 1)."""
    near, planes = _walls(x, lower, upper, h)
    return sum(
        float(ref.w_cubic(np.linalg.norm(x - image), h)) for m, image, _ in _images(x, near, planes) if m
    )


def prediction_terms(x, v, volume, dt, h, lower, upper, margin, realised=True):
    """(θ_i + Δt Dθ_i/Dt + own − 1, images) per particle, float64: θ_i from the positions and
    images; the linear change Δt Σ_j V_j (ṽ_i − R_m ṽ_j)·∇W(x_i − x_j^m) over the other particles
    and their images across i's near walls; ``own`` its own images summed exactly at
    x*_i = clip(x_i + Δt v_i) (the box inset by ``margin``) less those at x_i; ``images`` what the
    other particles' images add beyond their linear terms, summed at x* (across the walls within
    h of x*_i, on the planes of x_i) less at x. ṽ = (clip(x + Δt v) − x)/Δt where ``realised``, else v."""
    moved = np.clip(x + dt * v, lower + margin, upper - margin)
    vt = (moved - x) / dt if realised else v
    nxt = x + dt * vt
    base, extra = np.zeros(len(x)), np.zeros(len(x))
    for i in range(len(x)):
        near, planes = _walls(x[i], lower, upper, h)
        near_next, _ = _walls(nxt[i], lower, upper, h)  # reflected across the planes of x_i
        theta = volume[i] * (float(ref.w_cubic(0.0, h)) + _own_density(x[i], lower, upper, h))
        rate = 0.0
        for j in range(len(x)):
            if j == i or np.linalg.norm(x[i] - x[j]) >= h:
                continue
            for m, image, flip in _images(x[j], near, planes):
                r = x[i] - image
                w = volume[j] * float(ref.w_cubic(np.linalg.norm(r), h))
                slope = volume[j] * float(np.dot(vt[i] - flip * vt[j], ref.grad_w_cubic(r, h)))
                theta, rate = theta + w, rate + slope
                if m:
                    extra[i] -= w + dt * slope
            for m, image, _ in _images(nxt[j], near_next, planes):
                if m:
                    extra[i] += volume[j] * float(ref.w_cubic(np.linalg.norm(nxt[i] - image), h))
        own = volume[i] * (_own_density(moved[i], lower, upper, h) - _own_density(x[i], lower, upper, h))
        base[i] = theta + dt * rate + own - 1.0
    return base, extra


def predicted_sources(*args, realised=True, images=True) -> np.ndarray:
    """max(θ*_i − 1, 0) of :func:`prediction_terms`, the neighbours' images exact or linear."""
    base, extra = prediction_terms(*args, realised=realised)
    return np.maximum(base + (extra if images else 0.0), 0.0)


def _corner_cluster(rng) -> ParticleSet:
    """A jittered cluster in the corner of the floor and the wall x = −1, a third of it on the
    inset planes (a quarter spacing inside), some of those moving into the walls."""
    margin = 0.25 * SPACING
    corner = np.array([-1.0, -1.0, 0.0])
    x = corner + rng.uniform([margin, margin, -0.1], [0.15, 0.15, 0.1], size=(36, 3))
    x[:6, 0] = -1.0 + margin  # on the back wall's inset plane
    x[6:12, 1] = -1.0 + margin  # on the floor's
    x[12, :2] = -1.0 + margin  # on both (the edge)
    v = rng.normal(scale=0.5, size=x.shape)
    v[:6, 0] = -np.abs(v[:6, 0]) - 1.0  # into the wall
    v[6:12, 1] = -np.abs(v[6:12, 1]) - 1.0
    v[12, :2] = -1.5
    mass = 1000.0 * SPACING**3 * rng.uniform(1.2, 1.6, len(x))  # compressed: θ > 1 for most
    return ParticleSet(x, v, mass, np.full(len(x), FLUID))


def _predict(ws, dt):
    """One density prediction of every slot (the residual summed); its sources, slot order."""
    from warp_erosion.kernels import dfsph as k_dfsph
    from warp_erosion.kernels import dfsph_iterate as k_iterate
    from warp_erosion.kernels import dfsph_step as k_step
    from warp_erosion.passes.dfsph import _solve

    solve, packed, n = _solve(ws), ws.packed, ws.particle_count
    # v* = v + Δt·0: the pass's kernel before the first prediction, which fills Solve.realised
    realise = k_step.predict_velocity_kernel(ws.features.walls, realise=True)
    zero = wp.zeros(n, dtype=wp.vec3, device=ws.device)
    wp.launch(realise, n, [ws.model, ws.grid, packed, dt, zero, solve], device=ws.device)
    block = 128 if ws.device.is_cuda else 1
    wp.launch_tiled(
        k_iterate.predict_kernel(ws.features.walls, k_dfsph.DENSITY),
        dim=[(n + block - 1) // block],
        inputs=[ws.model, ws.grid, packed, dt, solve, 1],
        block_dim=block,
        device=ws.device,
    )
    factor = solve.factor.numpy()[:n].astype(np.float64)
    assert np.all(factor > 0.0)
    return packed.terms.numpy()[:n, 0].astype(np.float64) * dt * dt / (solve.relaxation * factor)


@pytest.mark.parametrize("lists", [None, 0])
def test_density_prediction_at_walls_matches_float64_with_realised_motion(device, lists):
    """The density solve's first prediction (listed pair coefficients, or the grid search with
    ``lists`` = 0) of a compressed cluster in a corner, particles on the inset planes moving into
    the walls: every source equals :func:`predicted_sources` (realised velocities, every image
    summed where the position update puts it), and differs by far more than the tolerance from
    the same with the raw velocities or with the neighbours' images linear (the test can fail).
    A later iteration (the solve's prediction counter > 0) holds the images' part of the first."""
    from warp_erosion.passes.dfsph import WALL_MARGIN, _solve

    rng = np.random.default_rng(18)
    scene = Scene(load_scene_config(copy.deepcopy(SCENE)), device=device)
    scene.particles = _corner_cluster(rng)
    sim = Simulation(scene, device, list_capacity=lists)  # set-up density pass: θ, α, lists
    ws, dt, h = sim.workspace, 0.004, sim.smoothing_length
    solve, packed, n = _solve(ws), ws.packed, sim.particle_count
    order = ws.grid.order.numpy()[:n]
    velocities = scene.particles.velocities[sim.state.ids.numpy()]  # particle order → ids
    motion = packed.motion.numpy().copy()
    motion[:, :3] = velocities[order]  # slot order
    packed.motion.assign(motion)
    source = _predict(ws, dt)

    x = packed.points.numpy()[:n, :3].astype(np.float64)
    v = motion[:n, :3].astype(np.float64)
    c, _ = ref.lattice_calibration(SPACING, h)
    volume = c * packed.points.numpy()[:n, 3].astype(np.float64) / 1000.0
    lower, upper = np.full(3, -1.0), np.full(3, 1.0)
    args = (x, v, volume, dt, h, lower, upper, WALL_MARGIN * SPACING)
    expected = predicted_sources(*args)
    assert np.count_nonzero(expected > 0.0) > n // 2
    tolerance = dict(rtol=1e-4, atol=2e-5)
    np.testing.assert_allclose(source, expected, **tolerance)
    for other in (predicted_sources(*args, realised=False), predicted_sources(*args, images=False)):
        assert np.abs(other - expected).max() > 100 * 2e-5
    stopped = np.any(np.clip(x + dt * v, -1.0 + 0.0125, 1.0 - 0.0125) != x + dt * v, axis=1)
    assert 0 < np.count_nonzero(stopped) < n

    # a later iteration: new velocities, the images' part held from the first prediction
    _, held = prediction_terms(*args)
    v2 = v + rng.normal(scale=0.5, size=v.shape)
    motion[:n, :3] = v2
    packed.motion.assign(motion)
    solve.predictions.assign(np.array([1, 0], dtype=np.int32))
    base, fresh = prediction_terms(x, v2, *args[2:])
    assert np.abs(fresh - held).max() > 100 * 2e-5
    np.testing.assert_allclose(_predict(ws, dt), np.maximum(base + held, 0.0), **tolerance)


def test_realised_velocity_is_the_displacement_to_the_inset_plane():
    """kernels/dfsph_wall.realised_velocity on single points: v where the step crosses no
    plane, (plane − x)/Δt on an axis that it crosses, v for Δt = 0."""
    from warp_erosion.kernels.dfsph_wall import realised_velocity

    moved = realised_velocity(False)

    @wp.kernel
    def run(
        x: wp.array(dtype=wp.vec3),
        v: wp.array(dtype=wp.vec3),
        dt: wp.array(dtype=float),
        out: wp.array(dtype=wp.vec3),
    ):
        i = wp.tid()
        out[i] = moved(x[i], v[i], dt[i], wp.vec3(-1.0), wp.vec3(1.0))

    cases = list(
        itertools.product(
            ([0.0, 0.0, 0.0], [-1.0, 0.5, 0.99], [0.9, -0.95, 0.0]),
            ([0.0, 0.0, 0.0], [-3.0, 2.0, 1.0], [40.0, -40.0, 0.5]),
            (0.0, 0.01, 0.05),
        )
    )
    x = np.array([c[0] for c in cases], np.float32)
    v = np.array([c[1] for c in cases], np.float32)
    dt = np.array([c[2] for c in cases], np.float32)
    out = wp.zeros(len(cases), dtype=wp.vec3, device="cpu")
    wp.launch(
        run,
        len(cases),
        [
            wp.array(x, dtype=wp.vec3, device="cpu"),
            wp.array(v, dtype=wp.vec3, device="cpu"),
            wp.array(dt, device="cpu"),
            out,
        ],
        device="cpu",
    )
    x64, v64, dt64 = x.astype(np.float64), v.astype(np.float64), dt.astype(np.float64)[:, None]
    step = np.where(dt64 > 0, dt64, 1.0)
    expected = np.where(dt64 > 0, (np.clip(x64 + step * v64, -1.0, 1.0) - x64) / step, v64)
    np.testing.assert_allclose(out.numpy(), expected, rtol=1e-5, atol=1e-5)
    assert np.any(np.abs(expected - v64) > 1.0)


def test_plan_names_the_realised_motion_only_with_walls(device):
    """``--plan``'s line of the density solve says it predicts with the realised velocities in
    a walled box, and says nothing of it without walls (nothing of it compiles there)."""
    reasons = []
    for walls in ("box", "none"):
        data = copy.deepcopy(SCENE)
        data["domain"]["walls"] = walls
        sim = Simulation(Scene(load_scene_config(data), device=device), device)
        steps = {p.name: p for p in sim.plan() if p.stage == "step"}
        reasons.append(steps["dfsph_pressure"].reason)
    assert "position update realises" in reasons[0] and "neighbours' wall images" in reasons[0]
    assert "realises" not in reasons[1] and "constant-density solve" in reasons[1]
