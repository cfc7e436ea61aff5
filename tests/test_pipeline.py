"""The step pipeline is assembled from the scene: only the passes a scene needs run."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

from warp_erosion.config import load_scene_config
from warp_erosion.scene import Scene, load_scene
from warp_erosion.solver import Simulation, SimulationBlowUp

BASE = {
    "simulation": {"fps": 50, "frames": 2},
    "domain": {"lower": [0, 0, 0], "upper": [0.2, 0.2, 0.2], "walls": "box"},
    "fluid": {"spacing": 0.02, "block": [{"lower": [0.04, 0.04, 0.04], "upper": [0.16, 0.12, 0.16]}]},
}


def _scene(**changes) -> Scene:
    data = copy.deepcopy(BASE)
    for key, value in changes.items():
        section, name = key.split("__")
        data[section][name] = value
    return Scene(load_scene_config(data))


def _launches_of_one_step(scene: Scene, device: str) -> dict[str, int]:
    sim = Simulation(scene, device)
    before = dict(sim.launch_counts)
    sim.step()
    return {k: v - before.get(k, 0) for k, v in sim.launch_counts.items() if v - before.get(k, 0)}


def test_zero_surface_tension_launches_no_surface_tension_kernel(device):
    with_st = _launches_of_one_step(_scene(fluid__surface_tension=0.07), device)
    without = _launches_of_one_step(_scene(fluid__surface_tension=0.0), device)
    assert with_st.pop("surface_tension") == 1
    assert "surface_tension" not in without
    assert with_st.pop("surface_normals") == 1  # Akinci 2013, the default model
    assert "surface_normals" not in without
    # Without it the force kernel also updates the velocities (nothing adds to a' after it).
    assert with_st.pop("integrate_velocities") == 1
    assert "integrate_velocities" not in without
    assert with_st == without  # nothing else differs


def test_no_walls_compiles_no_wall_code(device):
    # The wall projection lives in the position kernel, compiled in only for walls; the ghost
    # images only in the density and force kernels of a scene with walls.
    walls = Simulation(_scene(), device)
    none = Simulation(_scene(domain__walls="none"), device)
    for sim in (walls, none):
        before = dict(sim.launch_counts)
        sim.step()
        sim.launches = {k: v - before.get(k, 0) for k, v in sim.launch_counts.items() if v > before.get(k, 0)}
    assert "walls" not in walls.launches and walls.launches == none.launches
    from warp_erosion.kernels import density, forces, integrate

    for sim in (walls, none):  # the kernels each scene's features select
        f = sim.features
        sim.kernels = (
            integrate.integrate_positions_kernel(f.xsph, f.walls),
            density.density_pressure_kernel(f.eos, f.clamp_negative_pressure, f.walls),
            forces.fluid_forces_kernel(f.viscosity, f.solids, f.walls, f.artificial_viscosity),
        )
    assert all(a is not b for a, b in zip(walls.kernels, none.kernels, strict=True))
    plan_walls = {p.name: p for p in walls.plan()}["walls"]
    assert plan_walls.enabled and plan_walls.fused and plan_walls.kernel == "integrate_positions"


def test_plan_lists_left_out_passes_with_reasons(device):
    sim = Simulation(_scene(domain__walls="none"), device)
    plan = {p.name: p for p in sim.plan()}
    assert not plan["surface_tension"].enabled
    assert "surface_tension = 0" in plan["surface_tension"].reason
    assert not plan["walls"].enabled and "none" in plan["walls"].reason
    assert not plan["boundary_volume"].enabled
    assert plan["density_pressure"].enabled and plan["fluid_forces"].enabled
    # Launches of a step equal the enabled step passes of the plan.
    one = _launches_of_one_step(_scene(domain__walls="none"), device)
    assert set(one) == {p.name for p in sim.plan() if p.stage == "step" and p.enabled and not p.fused}
    assert plan["integrate_velocities"].fused  # no surface tension: the force kernel does it


def test_blow_up_stops_with_step_time_and_particle(device):
    sim = Simulation(_scene(), device)
    v = sim.state.velocities.numpy()
    v[7] = (np.nan, 0.0, 0.0)
    sim.state.velocities.assign(v)
    with pytest.raises(SimulationBlowUp) as info:
        sim.advance_frame()
    err = info.value
    assert err.particle == 7 and err.quantity == "non-finite velocity"
    # The first check comes after check_interval steps; replayed CUDA graphs check per frame.
    first_check = sim.steps_per_frame if sim.use_graph else 10
    assert err.step == first_check
    assert f"step {first_check}" in str(err) and "particle 7" in str(err)


def test_overflowing_velocity_is_named_like_a_non_finite_one(device):
    """Finite components whose float32 length overflows: the kernel counts the particle as
    non-finite, and the report must find the same particle for the same reason."""
    sim = Simulation(_scene(), device)
    v = sim.state.velocities.numpy()
    v[11] = (3e19, 3e19, 0.0)  # |v|² = 1.8e39 > float32 max
    sim.state.velocities.assign(v)
    with pytest.raises(SimulationBlowUp) as info:
        sim.check_stability()
    assert info.value.particle == 11 and info.value.quantity == "non-finite velocity"


def test_blow_up_advice_follows_how_the_step_was_chosen(device):
    fixed = Simulation(_scene(simulation__time_step=0.01), device)  # far above the bound
    fixed.state.velocities.assign(np.full((fixed.particle_count, 3), np.nan, np.float32))
    with pytest.raises(SimulationBlowUp, match=r"Lower \[simulation\]\.time_step to at most"):
        fixed.check_stability()
    auto = Simulation(_scene(), device)
    assert auto.features.adaptive and auto.dt_limit == "acoustic"
    auto.state.velocities.assign(np.full((auto.particle_count, 3), np.nan, np.float32))
    with pytest.raises(SimulationBlowUp, match=r"cfl") as info:
        auto.check_stability()
    assert "viscosity." not in str(info.value)  # more viscosity is no remedy at the bound


def test_runaway_speed_is_a_blow_up(device):
    sim = Simulation(_scene(simulation__max_speed=5.0), device)
    v = sim.state.velocities.numpy()
    v[3] = (50.0, 0.0, 0.0)
    sim.state.velocities.assign(v)
    with pytest.raises(SimulationBlowUp, match="speed") as info:
        sim.run(frames=1)
    assert info.value.particle == 3


def test_run_by_seconds_and_frames(device):
    sim = Simulation(_scene(simulation__time_step=0.0005), device)
    sim.run(seconds=0.03)  # 1.5 frames at 50 fps → rounded up to 2
    assert sim.frame == 2
    assert sim.time == pytest.approx(0.04)
    assert sim.step_count == 2 * 40  # 0.02 s frames of 0.0005 s steps
    with pytest.raises(ValueError, match="frames or seconds"):
        sim.run(frames=1, seconds=1.0)
    with pytest.raises(ValueError, match="non-negative"):
        sim.run(frames=-1)
    assert sim.positions().shape == (sim.particle_count, 3)
    assert sim.density().shape == (sim.particle_count,)


def test_fixed_time_step_above_bound_warns_or_refuses(caplog):
    scene = _scene(simulation__time_step=0.01)
    with caplog.at_level("WARNING"):
        Simulation(scene, "cpu")
    assert "exceeds the stable bound" in caplog.text and "acoustic" in caplog.text
    from warp_erosion.config import SceneError

    with pytest.raises(SceneError, match="strict"):
        Simulation(_scene(simulation__time_step=0.01, simulation__strict=True), "cpu")


def test_builtin_scenes_load_and_step(device):
    from importlib.resources import files

    names = sorted(p.name[:-5] for p in files("warp_erosion.scenes").iterdir() if p.name.endswith(".toml"))
    assert {"bunny_erosion", "bunny_hard", "bunny_melt", "dam_break", "drop", "sand_castle"} <= set(names)
    for name in names:
        sim = Simulation(load_scene(name), device)
        sim.step()
        assert np.all(np.isfinite(sim.positions()))


def test_adaptive_time_step_follows_the_flow(device):
    sim = Simulation(_scene(), device)
    assert sim.features.adaptive and sim.dt_limit == "acoustic"
    first = sim.dt
    sim.run(frames=3)
    # The first frame assumes the fastest fall the domain allows; later frames use the
    # measured maximum speed, which is lower here, so the step may only grow.
    assert sim.dt >= first
    assert sim.dt <= sim.dt_bound * (1 + 1e-9)
    assert sim.dt * sim.steps_per_frame == pytest.approx(sim.frame_dt)


def _by_id(sim, name):
    ids = sim.state.ids.numpy()
    return getattr(sim.state, name).numpy()[np.argsort(ids)]


@pytest.mark.parametrize("path", ["reorder", "graph"])
def test_fast_paths_match_the_plain_path(device, path):
    if path == "graph" and not device.startswith("cuda"):
        pytest.skip("CUDA graphs need a CUDA device")
    scene = _scene(fluid__xsph=0.1)
    plain = Simulation(scene, device)
    plain.reorder = False
    plain.use_graph = False
    fast = Simulation(scene, device)
    fast.reorder = path == "reorder" or fast.reorder
    fast.use_graph = path == "graph"
    for sim in (plain, fast):
        sim.run(frames=3)
    assert fast.step_count == plain.step_count
    for name in ("positions", "velocities"):
        a, b = _by_id(plain, name), _by_id(fast, name)
        # Summation order differs (neighbour order): float32 round-off, not a different answer.
        assert np.abs(a - b).max() < 1e-4, name
    if path == "graph":
        assert fast.launch_counts["fluid_forces"] == plain.launch_counts["fluid_forces"]


def test_the_reorder_gathers_into_the_grids_spare_buffer_or_its_own(device):
    # Every field fits the neighbour grid's spare bytes (12 a particle, free between builds), so
    # the frame reorder gathers into them; a carried array wider than that gets a buffer of its
    # own. Either way each particle's values travel with it: a carried vec4 holding each
    # particle's id (exact in float32 at this size) still matches the ids after the reorders.
    import warp as wp

    from warp_erosion.passes.frame import reorder_buffers

    sim = Simulation(_scene(), device)
    ws = sim.workspace
    views = reorder_buffers(ws)
    assert {v.ptr for v in views.values()} == {ws.neighbours.spare.ptr}
    assert "reorder.buffer" not in ws.scratch
    ids = sim.state.ids.numpy().astype(np.float32)
    tag = ws.carried_array("test.tag", ids.shape, wp.vec4)
    tag.assign(np.repeat(ids[:, None], 4, axis=1))
    views = reorder_buffers(ws)
    own = ws.scratch["reorder.buffer"]
    assert own.capacity == tag.capacity and {v.ptr for v in views.values()} == {own.ptr}
    before = sim.state.positions.numpy()[np.argsort(sim.state.ids.numpy())]
    sim.run(frames=2)
    assert sim.launch_counts["reorder"] > 0
    ids_now = sim.state.ids.numpy().astype(np.float32)
    np.testing.assert_array_equal(tag.numpy(), np.repeat(ids_now[:, None], 4, axis=1))
    assert not np.array_equal(sim.state.ids.numpy(), np.sort(sim.state.ids.numpy()))  # it reordered
    assert not np.array_equal(_by_id(sim, "positions"), before)  # and moved


def test_verlet_velocity_update_in_the_force_kernel_matches_its_own_pass(device, monkeypatch):
    # Without surface tension the force kernel ends the Verlet step itself; forcing the
    # separate pass (a surface-tension pass that adds exactly 0) must give the same run.
    from warp_erosion.model.features import Features

    scene = _scene(fluid__surface_tension=0.0)
    fused = Simulation(scene, device)
    # σ = 0: the pass adds nothing. Forced from the start, so that the workspace allocates what
    # the separate update needs (a' apart from a).
    of = Features.of
    monkeypatch.setattr(
        Features, "of", classmethod(lambda cls, s: dataclasses.replace(of(s), surface_tension=True))
    )
    separate = Simulation(scene, device)
    monkeypatch.undo()
    for sim in (fused, separate):
        for _ in range(6):
            sim.step()
    assert fused.launch_counts["integrate_velocities"] == 0
    assert separate.launch_counts["integrate_velocities"] == 6
    for name in ("positions", "velocities"):
        # Equal on the CPU; on CUDA the force kernel's fast math may round differently.
        np.testing.assert_allclose(
            _by_id(fused, name), _by_id(separate, name), rtol=0, atol=1e-6, err_msg=name
        )


@pytest.mark.parametrize("ratio", [1.5, 2.0, 3.0])
def test_neighbour_lists_hold_every_neighbour_of_a_settling_fluid(device, ratio):
    # The default capacity (the lattice sites within h, rounded up to a multiple of 8) leaves
    # room for the compression of a settling column:
    # no particle of a column settling on the floor needs the force kernel's fallback search.
    sim = Simulation(_scene(fluid__smoothing_ratio=ratio), device)
    for _ in range(20):
        sim.step()
    counts = sim.workspace.packed.neighbour_count.numpy()
    assert 0 < counts.max() <= sim.list_capacity


def test_mesh_block_fills_the_mesh_with_fluid(device):
    data = copy.deepcopy(BASE)
    data["domain"]["upper"] = [0.4, 0.4, 0.4]
    data["fluid"]["block"] = [
        {
            "shape": "mesh",
            "mesh": "sphere",
            "scale": 0.15,
            "translation": [0.2, 0.2, 0.2],
            "velocity": [0.0, -1.0, 0.0],
        }
    ]
    scene = Scene(load_scene_config(data), device=device)
    volume = 4.0 / 3.0 * np.pi * 0.15**3
    assert scene.fluid_particle_count * 0.02**3 == pytest.approx(volume, rel=0.03)
    np.testing.assert_array_equal(scene.particles.velocities[:, 1], -1.0)


def test_overflowing_velocity_is_reported_as_non_finite(device):
    sim = Simulation(_scene(), device)
    v = sim.state.velocities.numpy()
    v[5] = (3e38, 3e38, 0.0)  # finite components, but the float32 length overflows
    sim.state.velocities.assign(v)
    with pytest.raises(SimulationBlowUp) as info:
        sim.check_stability()
    assert info.value.particle == 5 and info.value.quantity == "non-finite velocity"


def test_fluid_never_starts_within_half_a_spacing_of_a_wall(device):
    data = copy.deepcopy(BASE)
    data["domain"]["upper"] = [0.4, 0.4, 0.4]
    # A sphere resting on the floor: its lattice is not aligned with the walls.
    data["fluid"]["block"] = [
        {"shape": "mesh", "mesh": "sphere", "scale": 0.1, "translation": [0.2, 0.103, 0.2]}
    ]
    scene = Scene(load_scene_config(data), device=device)
    assert scene.particles.positions[:, 1].min() >= 0.5 * 0.02 * (1 - 1e-5)
    sim = Simulation(scene, device)
    assert sim.density().max() < 1000.0 * 1.01  # no particle meets its own ghost
