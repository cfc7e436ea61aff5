"""Rivers (issue 21): emitters, sinks and moving solids.

The kernels against float64 NumPy brute force (emission placement, the sink test, the rigid
motion), and the simulation: emission rate and velocity as configured, no emitted particle
within half a spacing of another, sinks retire exactly what enters them, moving samples follow
the prescribed motion to float32 round-off, the mass budget is exact, inactive slots stay out
of everything, and a run resumed in the middle of emission equals an uninterrupted one.
"""

from __future__ import annotations

import copy
import math
import re
from collections import Counter

import numpy as np
import pytest
import warp as wp

from warp_erosion.config import load_scene_config
from warp_erosion.kernels import motion as k_motion
from warp_erosion.kernels import sources as k_sources
from warp_erosion.model import FLUID, INACTIVE, SOLID, ParticleSet, ParticleState
from warp_erosion.model.sources import (
    EmitterSchedule,
    axis_angle_matrix,
    emitter_sites,
    euler_matrix,
    rigid_transform,
)
from warp_erosion.neighbours import NeighbourGrid
from warp_erosion.scene import Scene
from warp_erosion.solver import Simulation

S = 0.02
RIVER = {
    "simulation": {"fps": 50, "time_step": 6.5e-4, "capacity": 2600},
    "domain": {"lower": [0, 0, 0], "upper": [0.4, 0.2, 0.12], "walls": "box", "restitution": 0.0},
    "fluid": {
        "spacing": S,
        "artificial_viscosity": 0.1,
        "block": [{"lower": [0.0, 0.0, 0.0], "upper": [0.4, 0.06, 0.12], "velocity": [0.5, 0, 0]}],
    },
    "emitter": [
        {"shape": "rectangle", "center": [0.03, 0.07, 0.06], "size": [0.1, 0.06], "velocity": [0.5, 0, 0]}
    ],
    "sink": [{"shape": "box", "lower": [0.34, 0.0, 0.0], "upper": [0.4, 0.2, 0.12]}],
    "solid": [
        {
            "mesh": "box",
            "name": "rock",
            "scale": [0.06, 0.04, 0.06],
            "translation": [0.2, 0.02, 0.06],
            "erosion_rate": 50.0,
            "critical_stress": 0.0,
        }
    ],
}


def _sim(data: dict, device: str = "cpu") -> Simulation:
    sim = Simulation(Scene(load_scene_config(copy.deepcopy(data)), device=device), device)
    sim.use_graph = False
    return sim


def _with(**tables) -> dict:
    data = copy.deepcopy(RIVER)
    data.update(tables)
    return data


# ------------------------------------------------------------------------------------------
# Kernels against float64 NumPy
# ------------------------------------------------------------------------------------------


def _state(points: np.ndarray, phase: np.ndarray, device) -> ParticleState:
    n = len(points)
    return ParticleState(ParticleSet(points, np.zeros((n, 3)), np.ones(n), phase), device)


def _emit_once(points, phase, sites, radius, device):
    """One emission of ``sites`` into the particles (test_sites, place_sites, count_emission)."""
    state = _state(points, phase, device)
    n = len(points)
    grid = NeighbourGrid((-0.2, -0.2, -0.2), (1.2, 1.2, 1.2), 0.04, n, device)
    grid.parking = True
    grid.build(state.positions, phase=state.phase)
    flags, rank, free = (wp.zeros(n, dtype=wp.int32, device=device) for _ in range(3))
    wp.launch(k_sources.flag_inactive, n, [state.phase, flags], device=device)
    wp.utils.array_scan(flags, rank, inclusive=False)
    wp.launch(k_sources.list_free, n, [flags, rank, free], device=device)
    m = len(sites)
    x = wp.array(sites.astype(np.float32), dtype=wp.vec3, device=device)
    accept, accept_rank = (
        wp.zeros(m, dtype=wp.int32, device=device),
        wp.zeros(m, dtype=wp.int32, device=device),
    )
    shift = wp.vec3(0.0)
    wp.launch(k_sources.test_sites, m, [grid.grid, state.struct, x, shift, radius, accept], device=device)
    wp.utils.array_scan(accept, accept_rank, inclusive=False)
    counts = wp.zeros(3, dtype=wp.int64, device=device)
    masses = wp.zeros(3, dtype=wp.float64, device=device)
    v, g = wp.vec3(0.5, -0.25, 0.125), wp.vec3(0.0, -9.81, 0.0)
    args = [
        x,
        shift,
        v,
        accept,
        accept_rank,
        flags,
        rank,
        free,
        0.008,
        1000.0,
        g,
        wp.int64(100),
        counts,
        state.struct,
    ]
    wp.launch(k_sources.place_sites_kernel(True), m, args, device=device)
    args = [accept, accept_rank, flags, rank, 0.008, counts, masses]
    wp.launch(k_sources.count_emission, 1, args, device=device)
    return state, accept.numpy(), counts.numpy(), masses.numpy()


@pytest.mark.parametrize("case", ["random", "coincident", "lone", "no free slot", "no sites blocked"])
def test_emission_places_exactly_the_free_sites_numpy_finds(device, case):
    rng = np.random.default_rng(7)
    sites = np.stack(np.meshgrid(*[np.arange(5) * S + 0.3] * 3, indexing="ij"), -1).reshape(-1, 3)
    if case == "lone":
        points = np.array([[0.31, 0.33, 0.35]])
        phase = np.array([INACTIVE])
    else:
        active = rng.uniform(0.28, 0.4, (60, 3))
        if case == "coincident":
            active[:10] = sites[rng.choice(len(sites), 10)]  # on a site exactly
            active[10:20] = active[:10]  # and twice
        if case == "no sites blocked":
            active += 10.0
        spare = 0 if case == "no free slot" else 200
        points = np.concatenate([active, np.zeros((spare, 3))])
        phase = np.array([FLUID] * 30 + [SOLID] * 30 + [INACTIVE] * spare)
    radius = 0.5 * S
    before = points.copy()
    state, accept, counts, masses = _emit_once(points, phase, sites, radius, device)
    # Brute force in float64: a site is free when no active particle lies within `radius`.
    live = before[phase != INACTIVE]
    d = (
        np.linalg.norm(sites[:, None, :] - live[None, :, :], axis=2)
        if len(live)
        else np.full((len(sites), 1), 9.0)
    )
    expected = d.min(axis=1) >= radius
    np.testing.assert_array_equal(accept.astype(bool), expected)
    free = np.flatnonzero(phase == INACTIVE)
    placed = min(int(expected.sum()), len(free))
    out = state.numpy(("positions", "velocities", "phase", "mass", "ids", "density"))
    filled = free[:placed]  # free slots in index order take the accepted sites in order
    np.testing.assert_array_equal(out["phase"][filled], FLUID)
    np.testing.assert_array_equal(out["phase"][free[placed:]], INACTIVE)
    np.testing.assert_allclose(out["positions"][filled], sites[expected][:placed], atol=1e-7)
    np.testing.assert_array_equal(
        out["velocities"][filled], np.tile(np.float32([0.5, -0.25, 0.125]), (placed, 1))
    )
    np.testing.assert_array_equal(out["ids"][filled], 100 + np.arange(placed))
    assert counts[k_sources.EMITTED] == placed and counts[k_sources.DROPPED] == expected.sum() - placed
    assert masses[k_sources.EMITTED] == placed * float(np.float32(0.008))
    untouched = phase != INACTIVE
    np.testing.assert_array_equal(out["positions"][untouched], before[untouched].astype(np.float32))


@pytest.mark.parametrize("shape", ["box", "half_space"])
def test_sinks_retire_exactly_the_fluid_inside(device, shape):
    rng = np.random.default_rng(3)
    points = rng.uniform(0.0, 1.0, (500, 3))
    points[:20] = [0.5, 0.5, 0.5]  # coincident, on the plane / a face
    phase = rng.choice([FLUID, SOLID, INACTIVE], 500, p=[0.7, 0.2, 0.1])
    mass = rng.uniform(0.001, 0.004, 500).astype(np.float32)
    state = ParticleState(ParticleSet(points, rng.normal(size=(500, 3)), mass, phase), device)
    if shape == "box":
        a, b = np.array([0.2, 0.3, 0.1]), np.array([0.5, 0.9, 0.6])
        inside = np.all((points >= a) & (points <= b), axis=1)
    else:
        a, b = np.array([0.5, 0.5, 0.5]), np.array([1.0, -2.0, 0.5])
        inside = (points - a) @ b > 0.0
    x32 = points.astype(np.float32).astype(np.float64)
    inside = np.all((x32 >= a) & (x32 <= b), axis=1) if shape == "box" else (x32 - a) @ b > 0.0
    retire = inside & (phase == FLUID)
    counts = wp.zeros(3, dtype=wp.int64, device=device)
    masses = wp.zeros(3, dtype=wp.float64, device=device)
    kinds = wp.array([0 if shape == "box" else 1], dtype=wp.int32, device=device)
    wa = wp.array([a], dtype=wp.vec3, device=device)
    wb = wp.array([b], dtype=wp.vec3, device=device)
    wp.launch(
        k_sources.retire_kernel(True), 500, [kinds, wa, wb, counts, masses, state.struct], device=device
    )
    out = state.numpy()
    np.testing.assert_array_equal(out["phase"] == INACTIVE, retire | (phase == INACTIVE))
    assert counts.numpy()[k_sources.SUNK] == retire.sum()
    assert masses.numpy()[k_sources.SUNK] == mass[retire].astype(np.float64).sum()
    # A retired slot holds exactly what a fresh spare slot holds.
    spare = ParticleState(
        ParticleSet(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(1), [INACTIVE]), device
    ).numpy()
    for name, values in out.items():
        np.testing.assert_array_equal(
            values[retire], np.repeat(spare[name], retire.sum(), axis=0), err_msg=name
        )
    kept = ~retire
    np.testing.assert_array_equal(out["positions"][kept], points[kept].astype(np.float32))


MOTIONS = {
    "translate": {"type": "translate", "velocity": [0.3, -0.1, 0.2]},
    "rotate": {
        "type": "rotate",
        "axis": [1.0, 2.0, -0.5],
        "angular_velocity": 2.5,
        "center": [0.5, 0.4, 0.5],
    },
    "keyframes": {
        "type": "keyframes",
        "center": [0.5, 0.5, 0.5],
        "keyframes": [
            {"time": 0.0},
            {"time": 0.3, "translation": [0.05, 0.0, 0.0], "rotation": [0.0, 0.0, 90.0]},
            {"time": 0.5, "translation": [0.05, 0.1, 0.0], "rotation": [30.0, 0.0, 170.0]},
        ],
    },
}


@pytest.mark.parametrize("kind", list(MOTIONS))
def test_the_motion_kernel_follows_the_float64_pose(device, kind):
    from warp_erosion.config import MotionConfig, from_dict

    motion = from_dict(MotionConfig, MOTIONS[kind])
    rng = np.random.default_rng(1)
    x0 = rng.uniform(0.3, 0.7, (300, 3))
    n0 = rng.normal(size=(300, 3))
    n0 /= np.linalg.norm(n0, axis=1, keepdims=True)
    phase = np.where(np.arange(300) < 280, SOLID, FLUID)
    p = ParticleSet(x0, np.zeros((300, 3)), np.ones(300), phase, normals=n0, object_id=np.zeros(300))
    state = ParticleState(p, device)
    for t in (0.0, 0.17, 0.42, 0.9):
        pose = rigid_transform(motion, np.array([0.5, 0.5, 0.5]), t)
        poses = k_motion.Poses()
        poses.moving = wp.array([1], dtype=wp.int32, device=device)
        poses.rotation = wp.array(pose.rotation[None].astype(np.float32), dtype=wp.mat33, device=device)
        for name in ("offset", "velocity", "omega", "pivot"):
            setattr(
                poses,
                name,
                wp.array(getattr(pose, name)[None].astype(np.float32), dtype=wp.vec3, device=device),
            )
        rest_x = wp.array(x0.astype(np.float32), dtype=wp.vec3, device=device)
        rest_n = wp.array(n0.astype(np.float32), dtype=wp.vec3, device=device)
        wp.launch(k_motion.move_solid_samples, 300, [poses, rest_x, rest_n, state.struct], device=device)
        out = state.numpy(("positions", "velocities", "normals"))
        x = x0.astype(np.float32).astype(np.float64) @ pose.rotation.T + pose.offset
        v = pose.velocity + np.cross(pose.omega, x - pose.pivot)
        eps = np.finfo(np.float32).eps
        s = slice(0, 280)
        np.testing.assert_allclose(out["positions"][s], x[s], rtol=0, atol=8 * eps * 1.0)
        np.testing.assert_allclose(out["velocities"][s], v[s], rtol=0, atol=8 * eps * (1 + np.abs(v).max()))
        np.testing.assert_allclose(out["normals"][s], n0[s] @ pose.rotation.T, rtol=0, atol=8 * eps)
        np.testing.assert_array_equal(out["positions"][280:], x0[280:].astype(np.float32))  # fluid: free


def test_poses_are_rigid_and_match_finite_differences():
    from warp_erosion.config import MotionConfig, from_dict

    for spec in MOTIONS.values():
        motion = from_dict(MotionConfig, spec)
        c = np.array([0.5, 0.5, 0.5])
        for t in (0.1, 0.35, 0.45):
            pose = rigid_transform(motion, c, t)
            np.testing.assert_allclose(pose.rotation @ pose.rotation.T, np.eye(3), atol=1e-12)
            h = 1e-6
            x0 = np.array([0.6, 0.3, 0.45])
            a, b = rigid_transform(motion, c, t - h), rigid_transform(motion, c, t + h)
            fd = ((b.rotation @ x0 + b.offset) - (a.rotation @ x0 + a.offset)) / (2 * h)
            x = pose.rotation @ x0 + pose.offset
            np.testing.assert_allclose(pose.velocity + np.cross(pose.omega, x - pose.pivot), fd, atol=1e-6)
    k = from_dict(MotionConfig, MOTIONS["keyframes"])
    end = rigid_transform(k, c, 0.5)
    np.testing.assert_allclose(end.rotation, euler_matrix([30.0, 0.0, 170.0]), atol=1e-12)
    np.testing.assert_allclose(axis_angle_matrix([0, 0, 1], math.pi / 2) @ [1, 0, 0], [0, 1, 0], atol=1e-15)


def test_emitter_sites_against_their_definition():
    from warp_erosion.config import EmitterConfig, from_dict

    rect = from_dict(EmitterConfig, {"center": [0.5, 0.4, 0.3], "size": [0.1, 0.06], "velocity": [0, 0, 2.0]})
    x = emitter_sites(rect, S)
    assert len(x) == 5 * 3
    np.testing.assert_allclose(x[:, 2], 0.3)  # in the plane through the centre, normal to v
    np.testing.assert_allclose(x.mean(axis=0), [0.5, 0.4, 0.3], atol=1e-12)
    gaps = np.linalg.norm(x[:, None] - x[None], axis=2) + np.eye(len(x))
    np.testing.assert_allclose(gaps.min(), S)
    disc = from_dict(
        EmitterConfig, {"shape": "disc", "center": [0, 0, 0], "radius": 0.05, "velocity": [1, 1, 0]}
    )
    x = emitter_sites(disc, S)
    assert np.all(np.linalg.norm(x, axis=1) <= 0.05 + 1e-12) and np.allclose(x @ [1, 1, 0], 0.0)
    assert len(x) == 21  # |(i, j)| ≤ 2.5 on the unit lattice
    box = from_dict(
        EmitterConfig, {"shape": "box", "lower": [0, 0, 0], "upper": [0.1, 0.1, 0.04], "level": 0.05}
    )
    x = emitter_sites(box, S)
    assert len(x) == 5 * 2 * 2 and x[:, 1].max() < 0.05
    sched = EmitterSchedule.of(rect, S, 1000.0 * S**3)
    assert sched.interval == pytest.approx(0.01) and [
        sched.layers_due(t) for t in (0, 0.0099, 0.01, 0.055)
    ] == [1, 1, 2, 6]


# ------------------------------------------------------------------------------------------
# The simulation
# ------------------------------------------------------------------------------------------


def test_emission_rate_and_velocity_as_configured():
    # No gravity, no solid, no sink, a rate of half the full flow: layers every 2 s/|v|.
    data = _with(solid=[], sink=[])
    data["simulation"]["gravity"] = [0.0, 0.0, 0.0]
    data["fluid"]["block"] = [{"lower": [0.3, 0.0, 0.0], "upper": [0.4, 0.04, 0.04]}]
    e = data["emitter"][0]
    from warp_erosion.scene import fluid_particle_mass

    mass = float(np.float32(fluid_particle_mass(load_scene_config(data).fluid)))
    e["rate"] = 0.5 * mass / S * 15 * 0.5  # 15 sites at 0.5 m/s: half the full flow
    e["start"], e["end"] = 0.01, 0.2
    sim = _sim(data)
    new = []
    while sim.time < 0.3:
        before = sim.mass_budget().emitted_count
        sim.step()
        count = sim.mass_budget().emitted_count
        if count > before:
            ids = sim.ids()
            fresh = ids >= sim.particle_count + before
            new.append((sim.time, sim.velocities()[fresh]))
    budget = sim.mass_budget()
    sched = sim.workspace.sources.schedules[0]
    assert sched.interval == pytest.approx(2 * S / 0.5)
    layers = sched.layers_due(0.3)
    assert layers == len(new) == math.ceil((0.2 - 0.01) / sched.interval)
    assert budget.emitted_count == 15 * layers and budget.dropped_count == 0
    assert budget.emitted == 15 * layers * float(np.float32(sim.scene.fluid_mass))
    rate = budget.emitted / (layers * sched.interval)
    assert rate == pytest.approx(e["rate"], rel=1e-9)
    for _, v in new:  # one step after placement: v + a dt with no force but the neighbours'
        np.testing.assert_allclose(v.mean(axis=0), [0.5, 0.0, 0.0], atol=0.02)


def test_no_emitted_particle_lands_within_half_a_spacing_of_another():
    # A box refilled at the least clearance, into a fluid with a few particles moved off the lattice.
    data = _with(solid=[], sink=[])
    data["emitter"] = [
        {"shape": "box", "lower": [0.0, 0.0, 0.0], "upper": [0.4, 0.12, 0.12], "level": 0.1, "clearance": 0.5}
    ]
    sim = _sim(data)
    ws = sim.workspace
    rng = np.random.default_rng(0)
    x = sim.state.positions.numpy()
    fluid = sim.state.phase.numpy() == FLUID
    x[fluid] += rng.uniform(-0.4 * S, 0.4 * S, (fluid.sum(), 3)).astype(np.float32)
    sim.state.positions.assign(x)
    ws.stage = "setup"
    sim.workspace.neighbours.build(sim.state.positions, phase=sim.state.phase)
    for _ in range(3):
        before = sim.state.phase.numpy().copy()
        ws.time = sim.time
        ws.sources.emit(ws)
        after = sim.state.numpy(("positions", "phase"))
        new = (before == INACTIVE) & (after["phase"] == FLUID)
        assert new.any()
        live = after["phase"] != INACTIVE
        p = after["positions"].astype(np.float64)
        d = np.linalg.norm(p[new][:, None] - p[live][None], axis=2)
        d[d == 0.0] = np.inf  # itself
        assert d.min() >= 0.5 * S
        sim.step()


def test_the_budget_is_exact_and_inactive_slots_stay_out():
    sim = _sim(RIVER)
    initial_ids = set(sim.ids(None)[sim.state.phase.numpy() != INACTIVE].tolist())
    for _ in range(4):
        sim.advance_frame()
        b = sim.mass_budget()
        assert b.total == b.initial + b.emitted - b.sunk
        assert b.emitted_count > 0 and b.sunk_count > 0
        h = sim.state.numpy()
        inactive = h["phase"] == INACTIVE
        assert np.all(h["ids"][inactive] == -1) and np.all(h["mass"][inactive] == 0)
        assert np.all(h["positions"][inactive] == 0) and np.all(h["density"][inactive] == 0)
        live = h["ids"][~inactive]
        assert len(set(live.tolist())) == len(live)  # ids unique; emitted ones new
        fresh = live[live >= sim.particle_count]
        assert not set(fresh.tolist()) & initial_ids
        assert fresh.max() < sim.particle_count + b.emitted_count
    assert b.eroded_fraction > 0.0
    assert sim.launch_counts["sinks"] == sim.step_count and sim.launch_counts["emission_report"] == 4


def test_a_full_capacity_warns_and_emits_less(caplog):
    data = _with()
    data["simulation"]["capacity"] = 0  # automatic: the emitter alone, over 60 frames
    data["simulation"]["frames"] = 2
    data["sink"] = []
    sim = _sim(data)
    spare = int(np.count_nonzero(sim.state.phase.numpy() == INACTIVE))
    assert spare == sim.workspace.sources.schedules[0].layers_due(2 / 50) * 15
    with caplog.at_level("WARNING"):
        sim.run(frames=6)
    b = sim.mass_budget()
    assert b.emitted_count == spare and b.dropped_count > 0
    assert any(
        "no free particle slot" in r.message and "[simulation].capacity" in r.message for r in caplog.records
    )


def test_moving_samples_follow_the_prescribed_motion_in_a_run():
    data = _with(emitter=[], sink=[])
    data["solid"][0]["motion"] = MOTIONS["rotate"] | {"center": [0.2, 0.03, 0.06], "axis": [0, 0, 1]}
    data["solid"][0]["erosion_rate"] = 0.0
    sim = _sim(data)
    rest = sim.scene.particles.positions  # the scene's particle k has id k
    for _ in range(2):
        sim.advance_frame()
    src = sim.workspace.sources
    pose = src.pose(0, sim.time)
    h = sim.state.numpy(("positions", "velocities", "ids", "phase"))
    solid = h["phase"] == SOLID
    x0 = rest[h["ids"][solid]].astype(np.float64)
    x = x0 @ pose.rotation.T + pose.offset
    np.testing.assert_allclose(h["positions"][solid], x, rtol=0, atol=8 * np.finfo(np.float32).eps)
    v = np.cross(pose.omega, x - pose.pivot)
    np.testing.assert_allclose(h["velocities"][solid], v, rtol=0, atol=1e-6)
    assert sim.launch_counts["move_solids"] == sim.step_count + 1  # every step and the set-up


def test_a_scene_without_them_launches_none_of_their_kernels():
    sim = _sim(_with(emitter=[], sink=[]))
    sim.run(frames=1)
    for name in ("sinks", "emit", "move_solids", "emission_report"):
        assert sim.launch_counts[name] == 0
        entries = [p for p in sim.plan() if p.name == name]
        assert entries and not any(p.enabled for p in entries)
    assert sim.workspace.sources is None and not sim.neighbours.parking


def test_launches_equal_the_plan_with_emitters_sinks_and_motion():
    data = _with()
    data["solid"][0]["motion"] = {"type": "translate", "velocity": [0.0, 0.0, 0.01]}
    sim = _sim(data)
    sched = sim.workspace.sources.schedules[0]
    plan = {(p.stage, p.name): p for p in sim.plan() if p.enabled and not p.fused}
    assert ("step", "emit") in plan and plan[("step", "emit")].when == "when an emitter is due"
    due, t, done = 0, 0.0, 0
    for frame in range(3):
        for _ in range(sim.steps_per_frame):
            if sched.layers_due(t) > done:
                due, done = due + 1, sched.layers_due(t)
            t += sim.dt
        t = (frame + 1) * sim.frame_dt
    before = Counter(sim.launch_counts)
    sim.run(frames=3)
    ran = sim.launch_counts - before
    steps = 3 * sim.steps_per_frame
    assert ran["emit"] == due and ran["sinks"] == steps and ran["move_solids"] == steps
    assert ran["emission_report"] == 3


def test_resume_in_the_middle_of_emission_equals_an_uninterrupted_run():
    data = _with()
    data["solid"][0]["motion"] = {"type": "rotate", "axis": [0, 1, 0], "angular_velocity": 1.0}
    whole = _sim(data)
    whole.run(frames=4)
    first = _sim(data)
    first.run(frames=2)
    assert first.mass_budget().emitted_count > 0
    saved = first.checkpoint()
    second = _sim(data)
    second.restore(saved)
    second.run(frames=2)
    assert second.state_digest() == whole.state_digest()
    assert second.mass_budget() == whole.mass_budget()


def test_the_usd_cache_writes_a_moving_solids_transform_per_frame(tmp_path):
    from pxr import Usd, UsdGeom

    from warp_erosion.output.usd_frames import UsdFrameWriter

    data = _with()
    data["solid"][0]["motion"] = {"type": "rotate", "axis": [0, 1, 0], "angular_velocity": 2.0}
    sim = _sim(data)
    writer = UsdFrameWriter(tmp_path / "c.usdc", sim, layout="single")
    sim.run(frames=2, writers=[writer])
    stage = Usd.Stage.Open(str(tmp_path / "c.usdc"))
    mesh = UsdGeom.Xformable(stage.GetPrimAtPath("/World/rock_mesh"))
    for frame in range(3):
        m = np.array(mesh.ComputeLocalToWorldTransform(frame)).T
        np.testing.assert_allclose(m, sim.workspace.sources.pose(0, frame / 50).matrix(), atol=1e-12)
    assert not np.allclose(np.array(mesh.ComputeLocalToWorldTransform(2)), np.eye(4))
    fluid = stage.GetPrimAtPath("/World/fluid").GetAttribute("ids").Get(2)
    assert len(fluid) == sim.state.count(FLUID) and -1 not in list(fluid)  # no inactive slot written


_E = {"shape": "rectangle", "center": [0.5, 0.5, 0.5], "size": [0.1, 0.1], "velocity": [1.0, 0, 0]}
_M = {"mesh": "sphere", "scale": 0.05, "translation": [0.5, 0.5, 0.5]}
HOSTILE = {
    "emitter without size": (
        {"emitter": [{"center": [0.5, 0.5, 0.5]}]},
        r"\[emitter\]\[0\]: a rectangle emitter needs `size`",
    ),
    "emitter at rest": (
        {"emitter": [_E | {"velocity": [0, 0, 0]}]},
        r"\[emitter\]\[0\]\.velocity = \[0\.0, 0\.0, 0\.0\]: expected a non-zero",
    ),
    "emitter size negative": (
        {"emitter": [_E | {"size": [0.1, -1]}]},
        r"\[emitter\]\[0\]\.size = \[0\.1, -1\.0\]: expected two lengths",
    ),
    "emitter of 1e60 sites": (
        {"emitter": [_E | {"size": [1e30, 1e30]}]},
        r"\[emitter\]\[0\]: ~.* lattice sites",
    ),
    "emitter outside": (
        {"emitter": [_E | {"center": [2.0, 0.5, 0.5]}]},
        r"\[emitter\]\[0\]\.size = \[0\.1, 0\.1\] about center \[2\.0, 0\.5, 0\.5\]: its lattice sites reach outside",
    ),
    "emitter too fast": (
        {"emitter": [_E | {"velocity": [1e3, 0, 0]}]},
        r"\[emitter\]\[0\]\.velocity = .*exceeds \[simulation\]\.max_speed",
    ),
    "emitter rate above the flow": (
        {"emitter": [_E | {"rate": 1e9}]},
        r"\[emitter\]\[0\]\.rate = 1000000000\.0: more than the full flow",
    ),
    "emitter negative rate": (
        {"emitter": [_E | {"rate": -1}]},
        r"\[emitter\]\[0\]\.rate = -1\.0: expected a value ≥ 0",
    ),
    "emitter ends first": (
        {"emitter": [_E | {"start": 2, "end": 1}]},
        r"\[emitter\]\[0\]\.end = 1\.0: expected a time after",
    ),
    "emitter clearance": (
        {"emitter": [_E | {"clearance": 0.1}]},
        r"\[emitter\]\[0\]\.clearance = 0\.1: expected a value ≥ 0\.5",
    ),
    "emitter shape": ({"emitter": [{"shape": "cube"}]}, r'\[emitter\]\[0\]\.shape = "cube": expected one of'),
    "box emitter level": (
        {"emitter": [{"shape": "box", "lower": [0.5, 0.5, 0.5], "upper": [0.6, 0.6, 0.6], "level": 0.1}]},
        r"\[emitter\]\[0\]\.level = 0\.1: expected a height above",
    ),
    "emitter typo": (
        {"emitter": [_E | {"velocty": [1, 0, 0]}]},
        r'\[emitter\]\[0\]\.velocty: unknown key \(did you mean "velocity"\?\)',
    ),
    "sink without normal": (
        {"sink": [{"shape": "half_space", "point": [0, 0, 0]}]},
        r"\[sink\]\[0\]: a half_space sink needs `normal`",
    ),
    "sink zero normal": (
        {"sink": [{"shape": "half_space", "point": [0, 0, 0], "normal": [0, 0, 0]}]},
        r"\[sink\]\[0\]\.normal = .*non-zero",
    ),
    "sink inside out": (
        {"sink": [{"lower": [0.5, 0.5, 0.5], "upper": [0.4, 0.6, 0.6]}]},
        r"\[sink\]\[0\]\.upper = .*must exceed lower",
    ),
    "sink NaN": (
        {"sink": [{"lower": [0, 0, float("nan")], "upper": [1, 1, 1]}]},
        r"\[sink\]\[0\]\.lower = \[0, 0, nan\]: expected a list of 3 numbers",
    ),
    "capacity negative": (
        {"simulation": {"capacity": -1}},
        r"\[simulation\]\.capacity = -1: expected a value ≥ 0",
    ),
    "capacity 1e12": (
        {"simulation": {"capacity": 10**12}, "emitter": [_E]},
        r"\[simulation\]\.capacity = 1000000000000: the scene would hold",
    ),
    "capacity below the scene": (
        {"simulation": {"capacity": 3}, "emitter": [_E]},
        r"\[simulation\]\.capacity = 3: below the scene's",
    ),
    "motion type": (
        {"solid": [_M | {"motion": {"type": "spin"}}]},
        r'\[solid\]\[0\]\.motion\.type = "spin": expected one of',
    ),
    "motion axis zero": (
        {"solid": [_M | {"motion": {"type": "rotate", "axis": [0, 0, 0]}}]},
        r"\[solid\]\[0\]\.motion\.axis = .*non-zero",
    ),
    "motion w not a number": (
        {"solid": [_M | {"motion": {"type": "rotate", "angular_velocity": "x"}}]},
        r"\[solid\]\[0\]\.motion\.angular_velocity = \"x\"",
    ),
    "keyframes missing": (
        {"solid": [_M | {"motion": {"type": "keyframes"}}]},
        r"\[solid\]\[0\]\.motion\.keyframes: type = \"keyframes\" needs",
    ),
    "keyframes out of order": (
        {"solid": [_M | {"motion": {"type": "keyframes", "keyframes": [{"time": 1}, {"time": 0.5}]}}]},
        r"\[solid\]\[0\]\.motion\.keyframes\[1\]\.time = 0\.5: expected a time after",
    ),
    "keyframes for a rotation": (
        {"solid": [_M | {"motion": {"type": "rotate", "keyframes": [{"time": 1}]}}]},
        r"\[solid\]\[0\]\.motion\.keyframes: only used with",
    ),
    "keyframe rotation huge": (
        {"solid": [_M | {"motion": {"type": "keyframes", "keyframes": [{"rotation": [1e39, 0, 0]}]}}]},
        r"\[solid\]\[0\]\.motion\.keyframes\[0\]\.rotation = .*float32",
    ),
}


@pytest.mark.parametrize("case", list(HOSTILE))
def test_a_hostile_river_key_is_one_line_naming_it(case):
    from warp_erosion.errors import InputError

    tables, pattern = HOSTILE[case]
    data = {"fluid": {"block": [{"lower": [0, 0, 0], "upper": [0.1, 0.1, 0.1]}]}, **copy.deepcopy(tables)}
    with pytest.raises(InputError) as info:
        Scene(load_scene_config(data), device="cpu")
    message = str(info.value)
    assert "\n" not in message and re.match(pattern, message), message


def test_the_cli_refuses_a_hostile_emitter_with_exit_2(tmp_path):
    import subprocess
    import sys

    scene = tmp_path / "s.toml"
    scene.write_text(
        '[[fluid.block]]\nlower = [0, 0, 0]\nupper = [0.1, 0.1, 0.1]\n[[emitter]]\nshape = "disc"\ncenter = [0.5, 0.5, 0.5]\n'
    )
    proc = subprocess.run(
        [sys.executable, "-m", "warp_erosion.run", str(scene), "--device", "cpu"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert lines[-1].startswith("error:") and "[emitter][0]: a disc emitter needs `radius`" in lines[-1]
