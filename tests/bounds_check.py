"""Fluid-only scenes run with Warp's array bounds checks on (``wp.config.mode = "debug"``):
every kernel is compiled with its ``assert(i >= 0 && i < arr.shape[0])`` on each array access,
so a kernel that indexes a solid-only field, which such a scene allocates empty
(kernels/fields.py ``SOLID_ONLY``), aborts the process. ``tests/test_solid_fields.py`` runs
this in a subprocess; by hand: ``python tests/bounds_check.py [--outputs]``.

The scenes cover what touches the solid-only fields in a scene that has solids: the emitters'
and sinks' slot clearing, the periodic loops, XSPH with Akinci surface tension, DFSPH, the frame
reorder, and (``--outputs``) the writers, a checkpoint and its resume, the surface mesher and
the splat renderer.
"""

from __future__ import annotations

import sys
import tempfile

import warp as wp


def _box(name: str, upper, block_upper, **fluid) -> dict:
    return {
        "name": name,
        "simulation": {"fps": 200.0, "frames": 2},
        "domain": {"lower": [0.0, 0.0, 0.0], "upper": list(upper), "walls": "box"},
        "fluid": {
            "spacing": 0.02,
            "block": [{"lower": [0.0, 0.0, 0.0], "upper": list(block_upper)}],
        }
        | fluid,
        "output": {"usd": ""},
    }


def scenes() -> dict[str, dict]:
    """Small fluid-only scenes, one for each way a kernel could reach a solid-only field."""
    river = _box("river", (0.6, 0.2, 0.12), (0.6, 0.06, 0.12), viscosity=0.05, sound_speed=20.0)
    river["fluid"]["block"][0]["velocity"] = [0.5, 0.0, 0.0]
    river["simulation"]["capacity"] = 1200
    river["emitter"] = [
        {"shape": "rectangle", "center": [0.03, 0.08, 0.06], "size": [0.1, 0.06], "velocity": [0.5, 0.0, 0.0]}
    ]
    river["sink"] = [{"shape": "box", "lower": [0.5, 0.0, 0.0], "upper": [0.6, 0.2, 0.12]}]
    periodic = _box("periodic", (0.16, 0.12, 0.08), (0.16, 0.12, 0.08), viscosity=0.01)
    periodic["domain"]["periodic"] = ["x", "z"]
    periodic["simulation"]["gravity"] = [0.0, 0.0, 0.0]
    periodic["fluid"]["block"][0]["velocity"] = [0.5, 0.0, 0.3]
    tension = _box(
        "xsph+akinci",
        (0.3, 0.3, 0.2),
        (0.12, 0.12, 0.12),
        xsph=0.3,
        surface_tension=0.05,
        surface_tension_model="akinci2013",
        gradient_correction="bonet_lok",
    )
    dfsph = _box("dfsph", (0.3, 0.2, 0.1), (0.12, 0.12, 0.1), solver="dfsph")
    return {s["name"]: s for s in (river, periodic, tension, dfsph)}


def run_scenes() -> None:
    import warp_erosion as we

    for name, data in scenes().items():
        sim = we.Simulation(we.load_scene(data, device="cpu"), device="cpu")
        assert sim.state.absent >= {"normals", "object_id", "remaining"}, name
        sim.run(frames=2)
        note = ""
        if sim.workspace.sources is not None:
            budget = sim.workspace.sources.budget()
            note = f", {budget['emitted_count']} emitted, {budget['sunk_count']} sunk"
        print(f"{name}: {sim.particle_count} slots, {sim.step_count} steps in bounds{note}", flush=True)


def run_outputs(directory: str) -> None:
    """The command line on a fluid-only scene with every writer (NPZ, USD, surface meshes as
    OBJ, splat images, a checkpoint), then its resume for one frame more."""
    from warp_erosion.run import main

    sets = {
        "fluid.spacing": "0.02",
        "simulation.fps": "200",
        "output.usd": '"dam.usda"',
        "output.surface_meshes": '["fluid"]',
        "output.surface_files": '"obj"',
        "render.images": "true",
        "render.width": "64",
        "render.height": "36",
    }
    args = ["scenes/dam_break.toml", "--device", "cpu", "--output", directory]
    for key, value in sets.items():
        args += ["--set", f"{key}={value}"]
    for extra in (["--frames", "2"], ["--frames", "3", "--resume"]):
        code = main([*args, *extra])
        if code not in (0, None):
            raise SystemExit(f"run.py exited {code}")
    print("writers, checkpoint and resume in bounds", flush=True)


def control() -> None:
    """The sink kernel compiled with the solid-only fields (as for a scene with solids) on the
    fluid-only river: it clears the fields of the slots it retires, which are empty here, so
    the bounds checks must abort the process (the test expects them to)."""
    import warp_erosion as we
    from warp_erosion.kernels import sources as k_sources

    sim = we.Simulation(we.load_scene(scenes()["river"], device="cpu"), device="cpu")
    src = sim.workspace.sources
    args = [src.sink_kinds, src.sink_a, src.sink_b, src.counts, src.masses, sim.state.struct]
    wp.launch(k_sources.retire_kernel(True), sim.particle_count, args, device="cpu")
    wp.synchronize()
    print("an out-of-bounds write went unnoticed", flush=True)


if __name__ == "__main__":
    wp.config.mode = "debug"  # before any module loads: bounds-checked array accesses
    wp.config.quiet = True
    if "--control" in sys.argv:
        control()
        sys.exit(0)
    run_scenes()
    if "--outputs" in sys.argv:
        with tempfile.TemporaryDirectory() as tmp:
            run_outputs(tmp)
