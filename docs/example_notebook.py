# %% [markdown]
# # warp_erosion in a notebook
#
# A worked example: a small block of water falls onto an erodible pebble. We build the scene
# in code from the configuration dataclasses (no TOML file), run a few frames, read the
# particle state back as NumPy arrays, render a frame with the point-splat renderer, and write
# a short USD cache for a DCC tool.
#
# Open it in Jupyter or VS Code (each `# %%` marker starts a cell) or run it as a script:
# `python docs/example_notebook.py` writes its files to a temporary directory and prints where
# (set `WARP_EROSION_EXAMPLE_OUT` to choose the directory). On a 2-core CPU it takes well under
# 20 s once Warp has compiled its kernels (the first run compiles them and caches them).

# %%
import dataclasses
import os
import tempfile
from pathlib import Path

import numpy as np
import warp as wp

import warp_erosion as we
from warp_erosion.output import split_by_phase

wp.config.log_level = wp.LOG_WARNING  # no "module loaded" lines
out_dir = Path(os.environ.get("WARP_EROSION_EXAMPLE_OUT") or tempfile.mkdtemp(prefix="warp_erosion_"))
out_dir.mkdir(parents=True, exist_ok=True)

# %% [markdown]
# ## 1. The scene, as dataclasses
#
# The dataclasses are those a scene file is read into; every field, its unit, default and limits
# are listed in `docs/scene_reference.md`. A 12 cm cube of fluid (spacing 2 cm: 6 × 6 × 6
# particles) starts above a sphere of radius 6 cm, volume-sampled at the fluid spacing, which
# erodes wherever the flow shears it harder than `critical_stress`.

# %%
config = we.SceneConfig(
    name="notebook_splash",
    simulation=we.SimulationConfig(fps=60.0, frames=8),
    domain=we.DomainConfig(lower=(0.0, 0.0, 0.0), upper=(0.3, 0.4, 0.3), walls="box"),
    fluid=we.FluidConfig(
        spacing=0.02,
        viscosity=0.05,  # Pa·s
        sound_speed=25.0,  # m/s, ≥ 10 × the impact speed
        block=[
            we.FluidBlock(
                shape="box", lower=(0.09, 0.15, 0.09), upper=(0.21, 0.27, 0.21), velocity=(0.0, -1.5, 0.0)
            )
        ],
    ),
    solid=[
        we.SolidConfig(
            mesh="sphere",  # built-in icosphere of radius 1 m ...
            scale=0.06,  # ... scaled to 6 cm
            translation=(0.15, 0.06, 0.15),
            name="pebble",
            sampling="volume",
            erosion_rate=10.0,  # k [1/(Pa·s)]
            critical_stress=0.05,  # τ_c [Pa]
        )
    ],
)

# Dataclasses built in code skip the checks a scene file gets. To apply them (unknown keys,
# types, limits, one-line errors naming the key), pass the same data through the loader:


def as_scene_dict(obj):
    """A config dataclass as the dict a TOML file would give (no None: TOML has no null)."""
    if dataclasses.is_dataclass(obj):
        return {
            f.name: as_scene_dict(v)
            for f in dataclasses.fields(obj)
            if (v := getattr(obj, f.name)) is not None
        }
    if isinstance(obj, (list, tuple)):
        return [as_scene_dict(v) for v in obj]
    return obj


config = we.load_scene_config(as_scene_dict(config))
try:
    we.load_scene_config({**as_scene_dict(config), "fluid": {"viscosty": 1.0}})
except we.SceneError as error:
    print("a typo is caught:", error)

# %% [markdown]
# ## 2. Particles, then a simulation
#
# `Scene` samples the solid and fills the fluid block (dropping fluid that overlaps the solid).
# `Simulation` assembles only the passes this scene needs; `plan()` says which and why.
# `device="auto"` picks CUDA when present, else the CPU.

# %%
scene = we.Scene(config)  # samples on Warp's default device
print(scene, f"— {scene.fluid_particle_count} fluid, {scene.solid_particle_count} solid")

sim = we.Simulation(scene, device="auto")
for p in sim.plan():
    print(f"[{'run ' if p.enabled else 'skip'}] {p.name:<20} {p.reason}")

# %% [markdown]
# ## 3. Run, streaming a USD cache
#
# The cache holds `/World/fluid` and `/World/solid` points with stable ids, one layer per frame;
# frame 0 is the initial state. `on_frame` is called after each finished frame.

# %%
usd_path = out_dir / "notebook_splash.usdc"
budget_0 = sim.mass_budget()


def usd_groups(s: we.Simulation) -> dict:
    data = s.state.numpy(("positions", "velocities", "ids", "density", "pressure", "phase"))
    data["widths"] = np.float32(config.fluid.spacing)
    return split_by_phase(data, data["phase"])


with we.UsdCacheWriter(usd_path, fps=config.simulation.fps) as usd:
    usd.write_frame(0, usd_groups(sim))
    sim.run(frames=config.simulation.frames, on_frame=lambda s: usd.write_frame(s.frame, usd_groups(s)))

print(sim)

# %% [markdown]
# ## 4. Results as NumPy
#
# Positions [m], velocities [m/s], density [kg/m³] and pressure [Pa] of one phase (fluid by
# default; `phase=None` for all particles). `mass_budget()` sums the mass per phase in float64:
# the total is conserved exactly when eroded samples detach into the fluid.

# %%
x = sim.positions()
rho = sim.density()
v = sim.velocities()
budget = sim.mass_budget()
speed = np.linalg.norm(v, axis=1)
print(f"fluid particles: {len(x)}, lowest at y = {x[:, 1].min():.3f} m, fastest {speed.max():.2f} m/s")
print(f"density: mean {rho.mean():.1f} kg/m³, range {rho.min():.1f} … {rho.max():.1f}")
print(
    f"mass [kg]: fluid {budget.fluid:.4f}, solid {budget.solid:.4f} (intact {budget.intact:.4f}), "
    f"{budget.detached} samples detached; total {budget.total:.6f} (start {budget_0.total:.6f})"
)

# %% [markdown]
# ## 5. A rendered frame
#
# Point splats (Botsch et al. 2005) coloured by phase. An `Image` shows itself when it is the
# last expression of a cell; the script saves it as PNG.

# %%
everything = sim.positions(phase=None)
phase = sim.state.phase.numpy()
live = phase != we.INACTIVE
camera = we.Camera.framing(everything[live], direction=(0.5, 0.6, 1.0), width=320, height=240)
pixels = we.render_splats(
    everything[live],
    None,  # no normals: every splat is a camera-facing, sphere-shaded disc
    0.75 * config.fluid.spacing,
    we.color_by(phase[live], "phase"),
    camera,
    device=sim.device,
)
image = we.Image(pixels)
png_path = image.save(out_dir / "frame.png")
print(f"wrote {png_path} ({image.width}×{image.height}) and {usd_path}")
image  # noqa: B018 (the cell's value: a notebook displays the Image)

# %% [markdown]
# ## 6. Reading the USD cache back

# %%
frames = we.read_usd_frames(usd_path)
last = frames[max(frames)]
print(f"{len(frames)} frames in the cache; last frame: {len(last['fluid']['positions'])} fluid points")
