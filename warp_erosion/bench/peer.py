"""The ``peer`` rows: NVIDIA Warp's own ``warp.examples.core.example_sph`` (imported, not copied)
on its own configuration, next to our solver on a scene that reproduces it (:func:`example_scene`);
the differences between the two are :data:`PEER_DIFFERENCES`, printed under the table
(:func:`differences_markdown`)."""

from __future__ import annotations

import warp as wp

from ..solver import SimulationBlowUp
from .table import BenchRow
from .timing import (
    Runner,
    blow_up_row,
    fixed_step,
    free_memory,
    mean_neighbours,
    memory_per_particle,
    pool_bytes,
    scoped_timers_off,
    simulation_runner,
    solver_row,
    time_runners,
)

__all__ = [
    "PEER_DIFFERENCES",
    "PEER_SCALED_H",
    "bench_peer",
    "differences_markdown",
    "example_classes",
    "example_scene",
]

PEER_SCALED_H = 0.3
"""h of the large peer case: the example's n = 80·20·20/h³ is then 1.19 M particles."""

PEER_DIFFERENCES = (
    "Integrator: the example's symplectic Euler (kick, drift and a bounds pass: 3 launches) against "
    "our Velocity Verlet, whose position update, wall projection and cell keys are one launch and "
    "whose velocity update runs inside the force kernel.",
    "Spacing: the example's lattice spacing is its h (0.8), jittered by 0.001 h, so its neighbours "
    "sit on the rim of the kernel; ours uses smoothing_ratio 1 for that row (spacing = h = 0.8, no "
    "jitter). The h/2 rows use spacing 0.4 with the same h = 0.8 (our smoothing_ratio 2).",
    "Mass and rest density: the example's m = 0.01 h³ with rest density 1 starts its fluid at "
    "ρ ≈ 0.016 (0.08 at h/2), so its pressure k(ρ - ρ0) is ≈ -20 everywhere; ours sets "
    "m = ρ0 / Σ W, so ρ = ρ0 = 1 at the start.",
    "Pressure force: the example's (p_i + p_j) / (2 ρ_j) with the opposite sign (docs/physics.md §5); "
    "ours the symmetric p_i/ρ_i² + p_j/ρ_j². Same EOS form (ideal gas, k = 20, p0 = 0), same "
    "viscosity μ = 0.025 (Müller), same gravity -0.1 m/s², no surface tension, no artificial "
    "viscosity (compiled out in ours), no pressure clamp.",
    "Boundaries: the example clamps x, z and the floor (no ceiling) and multiplies the normal "
    "velocity by -0.95; ours has all six walls of the 80³ box with restitution 0.95, plus mirrored "
    "wall particles in the density and force kernels.",
    "Blocks: the example's lattice starts on the walls (x = 0) with 62,499 of its 25×100×25 sites "
    "filled; ours fills the block 20×80×20 (10×40×10 at h/2) whole, half a spacing off the walls: "
    "62,500 particles. Its lattice points sit on hash-cell boundaries (x = k h, jittered by 0.001 h), "
    "so cells hold 0 to 8 particles instead of 1, which costs the neighbour loops of either solver "
    "time; the rows 'ours, …, example_sph's positions' start our solver from the example's exact "
    "initial positions (with our particle mass), so that their ratio compares the solvers, not the "
    "lattice placement.",
    "Neighbour grid: the example's wp.HashGrid of 25³ cells of size h aliases its 80-high column 4 "
    "times (2 at h/2); ours is a dense grid over the 80³ box, sorted by cell each step, its cells h/2 "
    "on CUDA and h on the CPU, coarsened to at most 32 cells per particle (0.78 ≈ h on CUDA here).",
    "Checks: ours reads back a NaN/speed check after every batch of steps (once per frame on CUDA, "
    "every 10 steps on the CPU: a device-to-host copy and a wait), and gathers the particle arrays "
    "into cell order before it; the example does neither.",
    "Timing: each of the example's timed frames restarts from its initial positions and "
    "velocities (its h/2 lattice blows apart within tens of substeps: its wrong-signed pressure "
    "repels); ours steps on, as a user would run it. `a→b neighbours` in the notes is the mean "
    "neighbour count at the start and at the end of the timed steps.",
    "The h/2 example is a subclass that re-lays the example's 62,499 particles with its own "
    "initialize_particles kernel at spacing h/2 after construction: its constructor computes n and "
    "allocates from h in one go, so no attribute can be set before its arrays are built.",
    "The scaled h/2 case (CUDA, or --full): the h/2 example with h = 0.3 instead of 0.8, so that its "
    "n = 80·20·20/h³ is 1.19 M particles (issue 8 quotes it at that size); its constructor assigns "
    "h = 0.8 itself, so a subclass property keeps 0.3, and n, mass, dt and its grid follow from h "
    "as the example's own note intends. Ours: the same scene at spacing 0.15, h 0.3.",
)


def example_scene(spacing: float, smoothing_length: float, block_upper) -> dict:
    """A scene dict reproducing ``example_sph``'s configuration as closely as our physics allows:
    its box, gravity, EOS constants, viscosity and dt, with a lattice of ``spacing`` filling
    ``[0, block_upper]`` and the given support radius (see :data:`PEER_DIFFERENCES`)."""
    return {
        "name": "example_sph_peer",
        "simulation": {**fixed_step(0.01 * smoothing_length), "gravity": [0.0, -0.1, 0.0]},
        "domain": {
            "lower": [0.0, 0.0, 0.0],
            "upper": [80.0, 80.0, 80.0],
            "walls": "box",
            "restitution": 0.95,
        },
        "fluid": {
            "rest_density": 1.0,
            "spacing": spacing,
            "smoothing_ratio": smoothing_length / spacing,
            "viscosity": 0.025,
            "artificial_viscosity": 0.0,
            "eos": "ideal_gas",
            "stiffness": 20.0,
            "rest_pressure": 0.0,
            "clamp_negative_pressure": False,
            "block": [{"shape": "box", "lower": [0.0, 0.0, 0.0], "upper": list(block_upper)}],
        },
    }


# ------------------------------------------------------------------------------------------------
# NVIDIA Warp's example_sph
# ------------------------------------------------------------------------------------------------


def differences_markdown() -> str:
    """:data:`PEER_DIFFERENCES` as the Markdown list written under a table that has peer rows."""
    lines = ["What differs between `example_sph` and our scene for it:", ""]
    return "\n".join(lines + [f"- {text}" for text in PEER_DIFFERENCES])


def example_classes() -> tuple[type, type, type]:
    """``example_sph.Example`` and two subclasses: re-laid at spacing h/2, and that at h =
    :data:`PEER_SCALED_H`. Raises ImportError where Warp ships without its examples."""
    from warp.examples.core import example_sph

    class ExampleHalfSpacing(example_sph.Example):
        """The example with its particles re-laid at lattice spacing h/2 by its own kernel: the
        same particle count, h, dt and box, its block halved on every side."""

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            spacing = 0.5 * self.smoothing_length
            wp.launch(
                example_sph.initialize_particles,
                dim=self.n,
                inputs=[self.x, spacing, 0.5 * self.width, 0.5 * self.height, 0.5 * self.length],
            )

    class ExampleHalfSpacingScaled(ExampleHalfSpacing):
        """The h/2 example with h = :data:`PEER_SCALED_H` instead of its 0.8: the constructor
        derives n, mass, dt and its grid from h (the example's own note: "change this to adjust
        number of particles"), so its assignment of 0.8 is ignored here."""

        smoothing_length = property(lambda self: PEER_SCALED_H, lambda self, value: None)

    return example_sph.Example, ExampleHalfSpacing, ExampleHalfSpacingScaled


def _example_runner(example_cls, device: str, substeps: int) -> Runner:
    """The example, warmed up; a batch is one ``step()`` (one frame) with
    ``sim_step_to_frame_ratio`` set to ``substeps``. Every batch starts from the example's initial
    positions and velocities (restored outside the timed span): its h/2 lattice blows apart within
    tens of substeps, which would time a thinning gas."""
    free_memory()
    pool_before = pool_bytes(device)
    with wp.ScopedDevice(device), scoped_timers_off():
        example = example_cls(stage_path=None)  # compiles/loads its module: not timed
        # copies: on the CPU, numpy() is a view of the device array itself
        x0, v0 = example.x.numpy().copy(), example.v.numpy().copy()

        def reset(x=example.x, v=example.v) -> None:
            x.assign(x0)
            v.assign(v0)

        example.sim_step_to_frame_ratio = 1
        example.step()  # warm-up: first hash-grid build and launch of every kernel
        bytes_pp, memory = memory_per_particle(device, pool_before, (example,), example.n)
        example.sim_step_to_frame_ratio = substeps
        reset()
        neighbours_start = mean_neighbours(example.x, example.smoothing_length, device)

    def finish(example=example) -> float:
        return mean_neighbours(example.x, example.smoothing_length, device)

    return Runner(
        example.step,
        substeps,
        reset,
        finish,
        example.n,
        bytes_pp,
        memory,
        neighbours_start,
        example.dt,
        [],
        x0,
    )


def bench_peer(
    device: str, substeps: int = 40, repeats: int = 5, warmup: int = 2, scaled: bool = False
) -> list[BenchRow]:
    """``example_sph`` on its own configuration and ours on the same, at lattice spacing h and h/2;
    ours twice: on our lattice filling the example's block, and from the example's own positions.
    With ``scaled`` also the h/2 case at h = :data:`PEER_SCALED_H` (1.19 M particles), the size
    at which issue 8 quotes the example."""
    wp.init()
    try:
        example, example_half, example_scaled = example_classes()
    except ImportError as exc:
        print(f"peer: skipped, warp.examples.core.example_sph is not importable ({exc})")
        return []
    h = 0.8  # the example's smoothing_length
    cases = [
        ("spacing h", example, h, h, (20.0, 80.0, 20.0)),
        ("spacing h/2", example_half, h, 0.5 * h, (10.0, 40.0, 10.0)),
    ]
    if scaled:
        label = f"spacing h/2, h {PEER_SCALED_H:g}"
        cases.append((label, example_scaled, PEER_SCALED_H, 0.5 * PEER_SCALED_H, (10.0, 40.0, 10.0)))
    rows = []
    for label, example_cls, h, spacing, block in cases:
        names = [
            f"warp example_sph, {label}",
            f"ours, {label}, our lattice",
            f"ours, {label}, example_sph's positions",
        ]
        scene = example_scene(spacing, h, block)
        try:
            theirs = _example_runner(example_cls, device, substeps)
            runners = [
                theirs,
                simulation_runner(scene, device, substeps, warmup),
                simulation_runner(scene, device, substeps, warmup, theirs.initial_positions),
            ]
            timings = time_runners(runners, device, repeats)
        except SimulationBlowUp as exc:
            rows += [blow_up_row("peer", name, exc) for name in names]
            continue
        finally:
            runners = theirs = None
            free_memory()
        notes = [f"symplectic Euler; step() with {substeps} substeps/frame (its own: 40)"]
        notes += [f"Velocity Verlet; smoothing_ratio {h / spacing:g}"] * 2
        for name, timing, note in zip(names, timings, notes, strict=True):
            rows.append(solver_row("peer", name, timing, note, ratio=timings[0].ms / timing.ms))
    return rows
