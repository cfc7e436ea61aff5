"""DFSPH (``[fluid] solver = "dfsph"``): steps against the float64 reference of both solves
(tests/reference_dfsph.py), the residual converging below tolerance, the plan, and bad keys."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import warp as wp

from warp_erosion.config import SceneError, load_scene_config
from warp_erosion.model import FLUID, SOLID, ParticleSet
from warp_erosion.passes.dfsph import CHEBYSHEV_RADIUS, jacobi_eigenvalue, jacobi_relaxation, read_stats
from warp_erosion.scene import Scene
from warp_erosion.solver import Simulation

try:
    from . import reference_dfsph as ref
except ImportError:  # pragma: no cover - depends on how pytest imports the file
    import reference_dfsph as ref

SPACING = 0.05
BASE = {
    "simulation": {"fps": 50, "time_step": 0.002},
    "domain": {"lower": [-1.0, -1.0, -1.0], "upper": [1.0, 1.0, 1.0], "walls": "none"},
    "fluid": {
        "solver": "dfsph",
        "spacing": SPACING,
        "viscosity": 0.05,
        "block": [{"lower": [0.0, 0.0, 0.0], "upper": [0.1, 0.1, 0.1]}],
    },
}


def _random_set(rng, fluid_count=48, solid_count=16) -> ParticleSet:
    """A jittered cluster (a coincident pair, a lone particle far off) above a patch of solid
    samples, with random velocities."""
    x = rng.uniform(0.0, 0.15, size=(fluid_count, 3))  # ~1.7 × the lattice's density
    x[1] = x[0]  # coincident
    x[2] = [0.8, 0.8, 0.8]  # alone
    v = rng.normal(scale=0.3, size=(fluid_count, 3)) - 2.0 * (x - 0.075)  # converging
    solid = np.column_stack(
        [
            rng.uniform(0.0, 0.15, solid_count),
            np.full(solid_count, -0.03),
            rng.uniform(0.0, 0.15, solid_count),
        ]
    )
    mass0 = 1000.0 * SPACING**3
    mass = np.concatenate([mass0 * rng.uniform(0.8, 1.2, fluid_count), np.full(solid_count, mass0)])
    phase = np.concatenate([np.full(fluid_count, FLUID), np.full(solid_count, SOLID)])
    object_id = np.concatenate([np.full(fluid_count, -1), np.zeros(solid_count, int)])
    return ParticleSet(
        np.vstack([x, solid]), np.vstack([v, np.zeros((solid_count, 3))]), mass, phase, object_id=object_id
    )


def _simulation(device, particles: ParticleSet, list_capacity: int | None = None, **fluid) -> Simulation:
    data = copy.deepcopy(BASE)
    data["fluid"].update(fluid)
    scene = Scene(load_scene_config(data), device=device)
    scene.particles = particles
    sim = Simulation(scene, device, list_capacity=list_capacity)
    sim.use_graph = False
    return sim


def _reference_steps(sim: Simulation, particles: ParticleSet, steps: int, box=None, closed=False):
    fl = sim.config.fluid
    fluid = particles.phase == FLUID
    lent = np.where(fluid, particles.mass, np.where(particles.phase == SOLID, particles.mass, 0.0))
    x, v = particles.positions, particles.velocities
    k_den = np.zeros(len(x))
    k_div = np.zeros(len(x))
    out, iterations, capped = None, [], []
    for _ in range(steps):
        out = ref.dfsph_step(
            x,
            v,
            lent,
            fluid,
            dt=sim.dt,
            h=sim.smoothing_length,
            spacing=fl.spacing,
            rho0=fl.rest_density,
            gravity=sim.config.simulation.gravity,
            mu=fl.viscosity,
            kappa_density=k_den,
            kappa_divergence=k_div,
            tol_density=fl.density_error,
            tol_divergence=fl.divergence_error,
            cap_density=fl.max_density_iterations,
            cap_divergence=fl.max_divergence_iterations,
            relaxation=jacobi_relaxation(fl.smoothing_ratio),
            chebyshev=CHEBYSHEV_RADIUS,
            box=box,
            closed=closed,
        )
        x, v, k_den, k_div = (
            out["positions"],
            out["velocities"],
            out["kappa_density"],
            out["kappa_divergence"],
        )
        iterations.append(out["iterations"])
        capped.append(out["capped"])
    out["capped_steps"] = np.array(capped)
    return out, np.array(iterations)


def _by_id(sim: Simulation, name: str) -> np.ndarray:
    values = getattr(sim.state, name).numpy()
    return values[np.argsort(sim.state.ids.numpy())]


@pytest.mark.parametrize(("iterations", "lists"), [(3, None), (100, None), (3, 0), (3, 128)])
def test_dfsph_steps_match_the_float64_reference(device, iterations, lists):
    """Two steps (the second warm-started from the first) of a random set with solids: a fixed
    number of Jacobi iterations per solve (tolerance unreachable), and the converging default.
    ``lists``: the neighbour lists' capacity (None: the default, which some of the crowded
    cluster's slots exceed; 0: every slot's solve terms searched on the grid; 128: every slot
    reads the listed coefficients G_e, H_e)."""
    rng = np.random.default_rng(7)
    particles = _random_set(rng)
    tol = 1e-7 if iterations == 3 else 1e-3
    keys = {
        "density_error": tol,
        "divergence_error": tol,
        "max_density_iterations": iterations,
        "max_divergence_iterations": iterations,
    }
    sim = _simulation(device, particles, list_capacity=lists, **keys)
    steps = 2
    for _ in range(steps):
        sim.step()
    expected, iterations_ref = _reference_steps(sim, particles, steps)
    fluid = particles.phase == FLUID
    scale_v = np.abs(expected["velocities"][fluid]).max()
    np.testing.assert_allclose(_by_id(sim, "positions")[fluid], expected["positions"][fluid], atol=1e-6)
    np.testing.assert_allclose(
        _by_id(sim, "velocities")[fluid], expected["velocities"][fluid], atol=2e-4 * scale_v
    )
    np.testing.assert_allclose(
        _by_id(sim, "density")[fluid], expected["density"][fluid], rtol=1e-4, atol=1e-3
    )
    pressure = expected["kappa_density"][fluid] * sim.config.fluid.rest_density
    np.testing.assert_allclose(
        _by_id(sim, "pressure")[fluid], pressure, rtol=1e-3, atol=1e-3 * pressure.max()
    )
    stats = read_stats(sim.workspace)
    assert stats["density"]["steps"] == steps
    assert iterations_ref.max() >= 1  # the solves had work to do
    for m, name in enumerate(("density", "divergence")):
        done = iterations_ref[:, m]
        if iterations == 3:  # the same iterations, step by step, up to the cap (never past it)
            assert stats[name]["max_iterations"] == done.max() <= 3
            assert stats[name]["iterations"] * steps == done.sum()
            assert stats[name]["capped"] == np.count_nonzero(expected["capped_steps"][:, m])
        else:
            assert stats[name]["capped"] == 0
            assert stats[name]["max_iterations"] == pytest.approx(done.max(), abs=1)


def test_dfsph_steps_in_a_periodic_box_match_the_minimum_image_reference(device):
    """A jittered lattice filling a box periodic along x, y and z (8³ sites, h = 2 spacings), with
    random velocities and sites moved across the seams: two steps against the float64 reference
    with minimum-image pairs and wrapped positions (every image summed once, none near a wall)."""
    rng = np.random.default_rng(12)
    side = 8 * SPACING
    axis = (np.arange(8) + 0.5) * SPACING
    x = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)
    x = np.mod(
        x + rng.normal(scale=0.15 * SPACING, size=x.shape) + [0.3 * SPACING, 0.0, -0.4 * SPACING], side
    )
    n = len(x)
    v = rng.normal(scale=0.3, size=(n, 3))
    particles = ParticleSet(x, v, 1000.0 * SPACING**3 * rng.uniform(0.9, 1.1, n), np.full(n, FLUID))
    data = copy.deepcopy(BASE)
    data["domain"] = {"lower": [0.0] * 3, "upper": [side] * 3, "walls": "none", "periodic": ["x", "y", "z"]}
    data["fluid"].update(density_error=1e-4, divergence_error=1e-4)
    scene = Scene(load_scene_config(data), device=device)
    scene.particles = particles
    sim = Simulation(scene, device)
    sim.use_graph = False
    for _ in range(2):
        sim.step()
    expected, iterations = _reference_steps(sim, particles, 2, box=([0.0] * 3, [side] * 3), closed=True)
    assert iterations.max() >= 1
    gap = _by_id(sim, "positions") - expected["positions"]
    np.testing.assert_allclose(gap - side * np.round(gap / side), 0.0, atol=1e-6)
    scale_v = np.abs(expected["velocities"]).max()
    np.testing.assert_allclose(_by_id(sim, "velocities"), expected["velocities"], atol=2e-4 * scale_v)
    np.testing.assert_allclose(_by_id(sim, "density"), expected["density"], rtol=1e-4, atol=1e-3)


def test_solve_residual_converges_below_tolerance(device):
    """A compressed block (lattice squeezed 10%) falls onto solids: both solves end each step
    below their tolerance within the cap, and the solve's own residual is what the log reports."""
    rng = np.random.default_rng(3)
    axis = np.arange(6) * SPACING * 0.9
    x = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3) + 0.001 * rng.normal(
        size=(216, 3)
    )
    n = len(x)
    particles = ParticleSet(x, np.zeros((n, 3)), np.full(n, 1000.0 * SPACING**3), np.full(n, FLUID))
    sim = _simulation(device, particles, density_error=1e-3, divergence_error=1e-3)
    for _ in range(5):
        sim.step()
    stats = read_stats(sim.workspace)
    for name in ("density", "divergence"):
        assert stats[name]["capped"] == 0
        assert stats[name]["max_residual"] <= 1e-3
        assert stats[name]["max_source"] <= 10 * 1e-3  # no single particle far above it
    assert stats["density"]["max_iterations"] >= 1  # the squeeze needed the solve


def test_chebyshev_weights_cut_the_iterations_of_a_column_at_rest(device, monkeypatch):
    """A hydrostatic column (the study's, 0.02 m, 0.2 m tall) for 40 steps with the Chebyshev
    weights (passes/dfsph.py's CHEBYSHEV_RADIUS) and without (ρ = 0: plain relaxed Jacobi): the
    same tolerance in at least 20% fewer density iterations (measured: 110 against 174)."""
    import warp_erosion.passes.dfsph as passes_dfsph
    from warp_erosion.study.scenes import hydrostatic_scene, study_simulation

    totals = {}
    for rho in (0.0, CHEBYSHEV_RADIUS):
        monkeypatch.setattr(passes_dfsph, "CHEBYSHEV_RADIUS", rho)
        sim = study_simulation(hydrostatic_scene(0.02, solver="dfsph", height=0.2), device)
        sim.use_graph = False
        total = 0.0
        while sim.step_count < 40:
            sim.advance_frame()
            s = sim.solver_stats["density"]
            assert s["capped"] == 0 and s["max_residual"] <= sim.config.fluid.density_error
            total += s["iterations"] * s["steps"]
        totals[rho] = total / sim.step_count
    assert totals[CHEBYSHEV_RADIUS] < 0.8 * totals[0.0]


def test_chebyshev_weights_do_not_push_past_the_clamp(device, monkeypatch):
    """A block squeezed by 10% and released: its kinetic energy after five steps with the
    Chebyshev weights stays within 10% of plain relaxed Jacobi's (weighting the particles whose
    source is clamped to 0 too carried the push past the clamp: 2.2× the energy)."""
    import warp_erosion.passes.dfsph as passes_dfsph

    rng = np.random.default_rng(3)
    axis = np.arange(6) * SPACING * 0.9
    x = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3) + 0.001 * rng.normal(
        size=(216, 3)
    )
    n = len(x)
    energy = {}
    for rho in (0.0, CHEBYSHEV_RADIUS):
        monkeypatch.setattr(passes_dfsph, "CHEBYSHEV_RADIUS", rho)
        particles = ParticleSet(x, np.zeros((n, 3)), np.full(n, 1000.0 * SPACING**3), np.full(n, FLUID))
        sim = _simulation(device, particles, density_error=1e-4, divergence_error=1e-4)
        for _ in range(5):
            sim.step()
        v = sim.state.velocities.numpy().astype(np.float64)
        energy[rho] = 0.5 * float((v * v).sum())
    assert energy[0.0] > 0.0
    assert abs(energy[CHEBYSHEV_RADIUS] / energy[0.0] - 1.0) < 0.1


def test_dfsph_plan_runs_its_passes_and_skips_wcsph(device):
    rng = np.random.default_rng(1)
    sim = _simulation(device, _random_set(rng))
    steps = {p.name: p for p in sim.plan() if p.stage == "step"}
    for name in ("dfsph_advect", "dfsph_density", "dfsph_divergence", "dfsph_forces", "dfsph_pressure"):
        assert steps[name].enabled, name
    for name in ("integrate_positions", "density_pressure", "fluid_forces", "integrate_velocities"):
        assert not steps[name].enabled and "solver" in steps[name].reason, name
    sim.advance_frame()
    assert sim.solver_stats is not None
    after = {p.name: p for p in sim.plan() if p.stage == "step"}
    assert "last frame: DFSPH density" in after["dfsph_pressure"].reason
    assert sim.dt_limit != "acoustic"


@pytest.mark.parametrize(
    ("key", "value", "expected"),
    [
        ("solver", "iisph", "expected one of"),
        ("solver", 3, "expected"),
        ("density_error", 0.0, "> 0"),
        ("density_error", -1.0, "> 0"),
        ("density_error", float("nan"), ""),
        ("divergence_error", 0.9, "≤ 0.5"),
        ("max_density_iterations", 0, "≥ 1"),
        ("max_divergence_iterations", 2.5, "integer"),
        ("max_divergence_iterations", True, ""),
        ("max_density_iterations", 10**9, "≤ 10000"),
    ],
)
def test_hostile_dfsph_keys_name_key_and_value(key, value, expected):
    data = copy.deepcopy(BASE)
    data["fluid"][key] = value
    with pytest.raises(SceneError) as info:
        load_scene_config(data)
    message = str(info.value)
    assert f"[fluid].{key}" in message and "\n" not in message
    assert expected in message


def test_cubic_kernel_matches_reference(device):
    """w_cubic / grad_w_cubic and cubic_value_gradient (kernels/smoothing.py) against the float64 reference on random
    and awkward separations (r = 0, r = h/2, r = h, beyond); the reference integrates to 1 and
    its gradient matches central differences of W."""
    import warp as wp

    from warp_erosion.kernels.smoothing import cubic_value_gradient, grad_w_cubic, w_cubic

    @wp.kernel
    def evaluate(
        r: wp.array(dtype=wp.vec3),
        h: float,
        w: wp.array(dtype=float),
        g: wp.array(dtype=wp.vec3),
        both: wp.array(dtype=wp.vec4),
    ):
        i = wp.tid()
        w[i] = w_cubic(wp.dot(r[i], r[i]), h)
        g[i] = grad_w_cubic(r[i], h)
        both[i] = cubic_value_gradient(r[i], h)

    h = 0.1
    rng = np.random.default_rng(5)
    r = rng.normal(size=(400, 3)) * 0.05
    r[0] = 0.0
    r[1] = [0.5 * h, 0.0, 0.0]
    r[2] = [0.0, h, 0.0]
    r[3] = [0.0, 0.0, 1.5 * h]
    rw = wp.array(r.astype(np.float32), dtype=wp.vec3, device=device)
    w = wp.zeros(len(r), float, device=device)
    g = wp.zeros(len(r), wp.vec3, device=device)
    both = wp.zeros(len(r), wp.vec4, device=device)
    wp.launch(evaluate, len(r), [rw, h, w, g, both], device=device)
    r64 = r.astype(np.float32).astype(np.float64)
    want_w = ref.w_cubic(np.linalg.norm(r64, axis=1), h)
    want_g = ref.grad_w_cubic(r64, h)
    for got_w, got_g in ((w.numpy(), g.numpy()), (both.numpy()[:, 3], both.numpy()[:, :3])):
        np.testing.assert_allclose(got_w, want_w, rtol=1e-5, atol=1e-6 * want_w.max())
        np.testing.assert_allclose(got_g, want_g, rtol=1e-4, atol=1e-5 * np.abs(want_g).max())
    assert want_w[2] == want_w[3] == 0.0 and not np.any(want_g[[0, 2, 3]])
    # The reference itself: ∫W dV = 1 (radial quadrature) and ∇W = dW/dr r̂ by differences.
    s = np.linspace(0.0, h, 20001)
    assert np.trapezoid(4 * np.pi * s**2 * ref.w_cubic(s, h), s) == pytest.approx(1.0, rel=1e-6)
    d = 1e-6
    x = r64[4:20]
    fd = np.stack(
        [
            (
                ref.w_cubic(np.linalg.norm(x + d * e, axis=1), h)
                - ref.w_cubic(np.linalg.norm(x - d * e, axis=1), h)
            )
            / (2 * d)
            for e in np.eye(3)
        ],
        axis=1,
    )
    np.testing.assert_allclose(ref.grad_w_cubic(x, h), fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())


@pytest.mark.parametrize("ratio", [1.2, 1.5, 2.0, 3.0])
def test_density_calibration_matches_reference(ratio):
    """c and the minimum support of passes/dfsph.py against the reference's own lattice sums;
    c Σ m W_cubic over the rest lattice is then ρ0 (the mass is the poly6 one)."""
    from warp_erosion.model.assembly import poly6_lattice_sum
    from warp_erosion.passes.dfsph import kernel_calibration

    spacing = 0.01
    h = ratio * spacing
    c, support = kernel_calibration(spacing, h)
    c_ref, support_ref = ref.lattice_calibration(spacing, h)
    assert c == pytest.approx(c_ref, rel=1e-12) and support == support_ref
    assert support == {1.2: 5, 1.5: 14, 2.0: 20, 3.0: 69}[ratio]
    n = int(np.ceil(ratio))
    axis = np.arange(-n, n + 1) * spacing
    grid = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)
    mass = 1000.0 / poly6_lattice_sum(spacing, h)
    rho = c * mass * ref.w_cubic(np.linalg.norm(grid, axis=1), h).sum()
    assert rho == pytest.approx(1000.0, rel=1e-9)


def test_default_bunny_scene_runs_with_dfsph_and_erodes(device):
    """scenes/bunny_erosion.toml with ``solver = "dfsph"``, coarsened (fluid 0.05 m, bunny 0.03 m)
    so that the wave reaches the bunny in 8 frames: the solves report each frame, the erosion
    law reads a wall shear stress from DFSPH's flow and wears samples away, the state stays finite."""
    import pathlib
    import tomllib

    data = tomllib.loads((pathlib.Path(__file__).parents[1] / "scenes" / "bunny_erosion.toml").read_text())
    data.pop("output", None)
    data.pop("render", None)
    data["fluid"].update(solver="dfsph", spacing=0.05)
    data["solid"][0]["spacing"] = 0.03
    sim = Simulation(Scene(load_scene_config(data), device=device), device)
    for _ in range(8):
        sim.advance_frame()
        assert sim.solver_stats is not None and sim.solver_stats["density"]["steps"] >= 1
    solid = sim.state.phase.numpy() == SOLID
    tau = sim.state.shear_stress.numpy()[solid]
    assert np.isfinite(sim.state.velocities.numpy()).all() and np.isfinite(tau).all()
    assert tau.max() > sim.config.solid[0].critical_stress  # the flow shears the bunny past τ_c
    assert sim.state.remaining.numpy()[solid].min() < 1.0  # and wears it
    assert sim.dt_limit != "acoustic"


def test_dfsph_step_is_bound_by_its_cfl_length_not_the_sound_speed():
    """DFSPH: dt ≤ cfl × DFSPH_CFL_LENGTH × h / v_max (no acoustic term); WCSPH keeps its own."""
    from warp_erosion.solver.timestep import DFSPH_CFL_LENGTH, step_limits

    common = dict(
        smoothing_length=0.04,
        sound_speed=25.0,
        max_speed=2.0,
        max_acceleration=0.0,
        viscosity=0.0,
        rest_density=1000.0,
        surface_tension=0.0,
    )
    bound, name = step_limits(**common, solver="dfsph").bound(0.4)
    assert name == "cfl" and bound == pytest.approx(0.4 * DFSPH_CFL_LENGTH * 0.04 / 2.0)
    bound, name = step_limits(**common).bound(0.4)
    assert name == "acoustic" and bound == pytest.approx(0.4 * 0.04 / 27.0)


def test_wall_projection_puts_a_particle_a_quarter_spacing_inside(device):
    """A lone particle driven through the floor ends WALL_MARGIN spacings above it, its normal
    velocity reflected with the restitution (0.5 here), its tangential velocity kept."""
    from warp_erosion.passes.dfsph import WALL_MARGIN

    data = copy.deepcopy(BASE)
    data["domain"].update(walls="box", restitution=0.5)
    data["fluid"]["viscosity"] = 0.0
    scene = Scene(load_scene_config(data), device=device)
    scene.particles = ParticleSet(
        np.array([[0.3, -0.99, 0.2]]), np.array([[0.5, -10.0, 0.0]]), np.array([0.1]), np.array([FLUID])
    )
    sim = Simulation(scene, device)
    sim.use_graph = False
    sim.step()  # 10 m/s × 2 ms = 2 cm: through the floor at y = -1
    x, v = sim.state.positions.numpy()[0], sim.state.velocities.numpy()[0]
    assert x[1] == pytest.approx(-1.0 + WALL_MARGIN * SPACING, abs=1e-6)
    assert x[0] == pytest.approx(0.3 + 0.5 * sim.dt, abs=1e-6)
    g = abs(sim.config.simulation.gravity[1])
    assert v[1] == pytest.approx(5.0 - g * sim.dt, rel=1e-4) and v[0] == pytest.approx(0.5, rel=1e-5)


def test_listed_coefficients_match_the_searched_terms_at_walls(device):
    """In a walled box (wall images, which the float64 reference has not), one prediction and
    one update from the same state read the same κ and Δv through the listed pair coefficients
    G_e, H_e as through the full pair terms on the grid (the lists hidden: capacity 0)."""
    from warp_erosion.bench.solver import standard_scene
    from warp_erosion.kernels import dfsph as k_dfsph
    from warp_erosion.kernels import dfsph_iterate as k_iterate
    from warp_erosion.kernels.model import Packed
    from warp_erosion.passes.dfsph import _solve

    data = standard_scene(512)
    data["fluid"]["solver"] = "dfsph"
    sim = Simulation(Scene(load_scene_config(data), device=device), device=device)
    sim.advance_frame()  # fallen onto the floor and the walls
    ws, n, dt = sim.workspace, sim.particle_count, sim.dt
    solve, packed = _solve(ws), ws.packed
    searched = Packed()
    for name in ("points", "motion", "terms", "surface", "neighbour_count", "correction"):
        setattr(searched, name, getattr(packed, name))
    searched.neighbours = wp.zeros((0, n), dtype=wp.int32, device=device)
    fluid = packed.motion.numpy()[:, 3] == FLUID
    terms = packed.terms.numpy().copy()
    terms[:, 0] = np.where(fluid, np.random.default_rng(5).uniform(0.0, 1.0, n), 0.0)
    motion = packed.motion.numpy().copy()
    x = packed.points.numpy()[:, :3].copy()
    gap = np.minimum(x - np.asarray(ws.config.domain.lower), np.asarray(ws.config.domain.upper) - x)
    near = gap.min(axis=1) < sim.smoothing_length
    assert np.count_nonzero(near & fluid) > 0
    walls = ws.features.walls
    for mode in (k_dfsph.DENSITY, k_dfsph.DIVERGENCE):
        kappa = []
        for p in (packed, searched):
            packed.terms.assign(terms)
            block = 128 if ws.device.is_cuda else 1
            wp.launch_tiled(
                k_iterate.predict_kernel(walls, mode),
                dim=[(n + block - 1) // block],
                inputs=[ws.model, ws.grid, p, dt, solve, 0],
                block_dim=block,
                device=device,
            )
            kappa.append(packed.terms.numpy()[:, 0].copy())
        assert np.count_nonzero(kappa[1]) > 0
        np.testing.assert_allclose(kappa[0], kappa[1], rtol=1e-4, atol=1e-4 * np.abs(kappa[1]).max())
    dv = []
    for p in (packed, searched):
        packed.terms.assign(terms)
        packed.motion.assign(motion)
        wp.launch(k_iterate.update_kernel(walls), n, [ws.model, ws.grid, p, dt, solve], device=device)
        dv.append(packed.motion.numpy()[:, :3] - motion[:, :3])
    assert np.abs(dv[1][near & fluid]).max() > 0
    np.testing.assert_allclose(dv[0], dv[1], atol=1e-5 * np.abs(dv[1]).max())


@pytest.mark.parametrize("ratio", [2.0, 4.0])
def test_jacobi_eigenvalue_matches_the_assembled_lattice_matrix(ratio):
    """λ_max of α A (passes/dfsph.py's Fourier formula) against the largest eigenvalue of the
    solves' matrix assembled brute force from the reference's kernel gradient, on a periodic 12³
    lattice (whose wave vectors 2πm/12 hold the maximising ones at both ratios): A = −D G with G
    the update (Δv_i = −Σ_j V (κ_i + κ_j) ∇W_ij) and D the prediction (s_i = Σ_j V (v_i − v_j)·∇W_ij),
    α = 1/a_ii with a_ii the DFSPH factor's diagonal."""
    n = 12
    axis = np.arange(n, dtype=np.float64)
    x = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)
    r = x[:, None, :] - x[None, :, :]
    r -= n * np.round(r / n)  # nearest periodic image
    grad = ref.grad_w_cubic(r, ratio)  # V = 1: it cancels in α A
    count = len(x)
    g_matrix = np.zeros((count, 3, count))  # Δv_i = −(G κ)_i
    g_matrix += np.transpose(grad, (0, 2, 1))
    g_matrix[np.arange(count), :, np.arange(count)] += grad.sum(axis=1)
    d_matrix = np.zeros((count, count, 3))  # s_i = Σ_j (v_i − v_j)·∇W_ij
    d_matrix -= grad
    d_matrix[np.arange(count), np.arange(count), :] += grad.sum(axis=1)
    a = d_matrix.reshape(count, 3 * count) @ g_matrix.reshape(3 * count, count)  # s per unit κ
    diag = np.einsum("ijk,ijk->i", grad, grad)  # a_ii at rest: |g_i|² = 0, Σ_j |∇W_ij|²
    np.testing.assert_allclose(np.diag(a), diag, rtol=1e-9)
    sym = a / np.sqrt(np.outer(diag, diag))  # α A is similar to this symmetric matrix
    lam = np.linalg.eigvalsh(sym).max()
    assert jacobi_eigenvalue(ratio) == pytest.approx(lam, rel=0.02)
    omega_j = jacobi_relaxation(ratio)
    assert omega_j * lam < 2.0  # Jacobi converges on every lattice mode
    # The Chebyshev weights converge on α A's eigenvalues up to (1 + ρ)/ω_J: above λ_max, with
    # 10% to spare for a flow's disorder; and on this (linear, unclamped) system they reduce a
    # random residual faster than the plain relaxed steps do, over a solve's typical length.
    assert (1.0 + CHEBYSHEV_RADIUS) / omega_j > 1.1 * lam
    scaled = a / diag[:, None]  # α A
    rhs = np.random.default_rng(5).normal(size=count)

    def residual(rho: float, steps: int) -> float:
        k = k_prev = np.zeros(count)
        omega = 1.0
        for step in range(1, steps + 1):
            k_hat = k + omega_j * (rhs - scaled @ k)
            if step >= 2:
                omega = 2.0 / (2.0 - rho**2) if step == 2 else 4.0 / (4.0 - rho**2 * omega)
                k_hat = k_prev + omega * (k_hat - k_prev)
            k_prev, k = k, k_hat
        return float(np.linalg.norm(rhs - scaled @ k))

    for steps in (3, 6, 12):
        assert residual(CHEBYSHEV_RADIUS, steps) < residual(0.0, steps)
    # No mode grows (one above (1 + ρ)/ω_J would by 200 steps); the lattice's null modes (uniform
    # and checkerboard κ, which push nothing) keep part of the residual.
    assert residual(CHEBYSHEV_RADIUS, 200) <= residual(CHEBYSHEV_RADIUS, 12)


def test_every_dfsph_stability_case_name_has_its_wcsph_case():
    """DFSPH_CASE_NAMES picks WCSPH cases by name: a renamed case must not drop out silently."""
    from warp_erosion.study import stability

    names = {case.name for case in stability.STABILITY_CASES}
    assert set(stability.DFSPH_CASE_NAMES) <= names
    assert sum(case.name.startswith("DFSPH: ") for case in stability.STABILITY_CASES) == len(
        stability.DFSPH_CASE_NAMES
    )


def _own_image_density(x, lower, upper, h: float) -> float:
    """Σ W over a point and its mirror images across the walls within h/2 (edges, corners), per
    unit volume: what the density pass sums for a lone particle in a walled box (float64)."""
    near = [a for a in range(3) if min(x[a] - lower[a], upper[a] - x[a]) < h]
    planes = [lower[a] if x[a] - lower[a] <= upper[a] - x[a] else upper[a] for a in range(3)]
    total = 0.0
    for m in range(8):
        if any((m >> a) & 1 and a not in near for a in range(3)):
            continue
        image = np.array([2.0 * planes[a] - x[a] if (m >> a) & 1 else x[a] for a in range(3)])
        total += float(ref.w_cubic(np.linalg.norm(x - image), h))
    return total


@pytest.mark.parametrize(
    "gap, velocity",
    [
        ((0.6, 0.6), (0.0, -3.0, 0.0)),  # approaching the floor: the curvature of W at q ≈ 0.5
        ((20.0, 0.3), (0.4, -5.0, 0.0)),  # through the margin: projected back onto it
        ((0.4, 0.7), (-2.0, -1.0, 1.0)),  # an edge: three images, one of them across both walls
    ],
)
def test_density_solve_predicts_own_wall_images_where_the_particle_goes(device, gap, velocity):
    """A lone heavy particle near the walls: the density solve's first source equals
    max(θ(x*) − 1, 0) of a float64 sum of its own images at x* = the wall projection of
    x + Δt v (kernels/dfsph_wall.py), which the linear prediction θ + Δt Dθ/Dt misses."""
    from warp_erosion.kernels import dfsph as k_dfsph
    from warp_erosion.kernels import dfsph_iterate as k_iterate
    from warp_erosion.passes.dfsph import WALL_MARGIN, _solve

    data = copy.deepcopy(BASE)
    data["domain"].update(walls="box", restitution=0.0)
    scene = Scene(load_scene_config(data), device=device)
    lower, upper = np.array(BASE["domain"]["lower"], float), np.array(BASE["domain"]["upper"], float)
    x = np.array([lower[0] + gap[0] * SPACING, lower[1] + gap[1] * SPACING, 0.2])
    mass = 5.0 * 1000.0 * SPACING**3  # θ > 1 alone, so the source is not clamped to 0
    scene.particles = ParticleSet(x[None], np.zeros((1, 3)), np.array([mass]), np.array([FLUID]))
    sim = Simulation(scene, device)  # the set-up density pass: θ, α, the lists at x
    ws, dt, h = sim.workspace, 0.002, sim.smoothing_length
    solve, v = _solve(ws), np.array(velocity, float)
    ws.packed.motion.assign(np.array([[*v, FLUID]], dtype=np.float32))
    # v* = v + Δt·0 as the pass runs it first: it keeps the realised velocities the prediction reads
    from warp_erosion.kernels import dfsph_step as k_step

    zero = wp.zeros(1, dtype=wp.vec3, device=device)
    realise = k_step.predict_velocity_kernel(ws.features.walls, realise=True)
    wp.launch(realise, 1, [ws.model, ws.grid, ws.packed, dt, zero, solve], device=device)
    wp.launch_tiled(
        k_iterate.predict_kernel(ws.features.walls, k_dfsph.DENSITY),
        dim=[1],
        inputs=[ws.model, ws.grid, ws.packed, dt, solve, 1],
        block_dim=128 if ws.device.is_cuda else 1,
        device=device,
    )
    source = float(solve.residual.numpy()[2])
    c, _ = ref.lattice_calibration(SPACING, h)
    volume = c * mass / 1000.0
    margin = WALL_MARGIN * SPACING
    x_next = np.clip(x + dt * v, lower + margin, upper - margin)
    expected = volume * _own_image_density(x_next, lower, upper, h) - 1.0
    assert expected > 0.0
    assert source == pytest.approx(expected, rel=2e-4)
    # the linear prediction differs by far more than that (the test can fail)
    theta = volume * _own_image_density(x, lower, upper, h)
    eps = 1e-7
    rate = (
        volume
        * (_own_image_density(x + eps * v, lower, upper, h) - _own_image_density(x, lower, upper, h))
        / eps
    )
    assert abs(theta + dt * rate - 1.0 - expected) > 0.01 * expected


def test_position_update_steps_with_the_density_solves_dt(device):
    """A lone particle falling freely while Δt changes between steps (as at a frame boundary):
    each position update moves it by the Δt of the density solve that set its velocity (the
    prediction θ + Δt Dθ/Dt it bounded), not the new step's."""
    scene = Scene(load_scene_config(copy.deepcopy(BASE)), device=device)
    scene.particles = ParticleSet(np.zeros((1, 3)), np.zeros((1, 3)), np.array([0.1]), np.array([FLUID]))
    sim = Simulation(scene, device)
    sim.use_graph = False
    g = sim.config.simulation.gravity[1]
    heights, speeds = [0.0], [0.0]
    for dt in (0.002, 0.0005, 0.0015):
        sim.dt = dt
        sim.step()
        heights.append(float(sim.state.positions.numpy()[0, 1]))
        speeds.append(float(sim.state.velocities.numpy()[0, 1]))
    assert speeds[1:] == pytest.approx([g * 0.002, g * 0.0025, g * 0.004], rel=1e-5)
    # x_{n+1} = x_n + Δt_{n-1} v_n: the second and third moves use 2 ms and 0.5 ms
    assert np.diff(heights) == pytest.approx(
        [0.0, 0.002 * speeds[1], 0.0005 * speeds[2]], rel=1e-5, abs=1e-12
    )


def test_both_layouts_of_the_pair_coefficients_step_alike(device):
    """The listed pair coefficients lie slot by slot on the CPU (``Solve.by_row`` 1) and in the
    lists' column layout on CUDA (0): the same sums from other addresses, so a frame of the
    dam break stepped with either layout, on one device, ends bit for bit the same. (This is
    how the CPU suite checks the CUDA layout's indexing.)"""
    from warp_erosion.bench.solver import standard_scene
    from warp_erosion.passes.dfsph import _solve

    data = standard_scene(512)
    data["fluid"]["solver"] = "dfsph"
    ends = []
    for flip in (False, True):
        sim = Simulation(Scene(load_scene_config(data), device=device), device=device)
        sim.use_graph = False
        solve = _solve(sim.workspace)
        if flip:
            solve.by_row = 1 - solve.by_row
        sim.advance_frame()
        sim.advance_frame()
        ends.append((solve.by_row, sim.step_count, _by_id(sim, "positions"), _by_id(sim, "velocities")))
    (row_a, steps_a, x_a, v_a), (row_b, steps_b, x_b, v_b) = ends
    assert row_a != row_b and steps_a == steps_b > 0
    assert np.abs(v_a).max() > 0.1  # the column is falling
    np.testing.assert_array_equal(x_a, x_b)
    np.testing.assert_array_equal(v_a, v_b)
