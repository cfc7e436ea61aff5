"""The scenes the studies run, and the helpers that build and start them."""

from __future__ import annotations

import copy
import dataclasses
import tomllib
import typing
from collections.abc import Iterable
from typing import Any

import warp as wp

from ..config import SceneConfig, load_scene_config
from ..scene import Scene, builtin_scene_path
from ..solver import Simulation

FRONT_FPS = 120.0
"""Output rate of the dam-break runs: the front is read every 1/120 s (ΔT ≈ 0.08)."""
HYDROSTATIC_FPS = 500.0
"""Output rate of the hydrostatic runs: the relaxation damps velocities once per frame."""


def deep_merge(base: dict, overrides: dict) -> dict:
    """``base`` with ``overrides`` merged in, table by table, as a new dict: a case or a setting
    changes a few keys of a scene and shares nothing with the base or the other cases."""
    out = copy.deepcopy(base)
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def has_config_key(dotted: str) -> bool:
    """Whether this build's scene schema has the key ``"section.key"`` (or the table ``"section"``)."""
    cls: Any = SceneConfig
    for part in dotted.split("."):
        if not dataclasses.is_dataclass(cls):
            return False
        hints = typing.get_type_hints(cls)
        if part not in hints:
            return False
        cls = hints[part]
        if typing.get_origin(cls) is list:
            (cls,) = typing.get_args(cls)
    return True


def _whole_layers(length: float, spacing: float) -> float:
    """``length`` rounded to a whole number (≥ 1) of lattice layers of ``spacing``."""
    return max(1, round(length / spacing)) * spacing


def dam_break_scene(
    spacing: float | None = None,
    cfl: float | None = None,
    eos: str = "tait",
    *,
    time_step: float | str | None = None,
    no_slip: str = "none",
    solver: str = "wcsph",
) -> dict:
    """scenes/dam_break.toml with the given overrides, output at :data:`FRONT_FPS`, run by
    ``solver`` ("wcsph", or "dfsph", which ignores the EOS).

    The column and the tank depth are rounded to whole lattice layers of the spacing, so that
    the column keeps its 1 : 2 shape and fills the depth at every spacing (at 0.014 m the
    scene's 0.2 × 0.4 m column would hold a 0.196 × 0.392 m lattice: 4% less water, a slower
    surge, and an error that looks smaller for the wrong reason). Spacings that divide 0.2 m
    (0.02, 0.0133, 0.01, 0.00667) leave the column as the scene has it.
    ``eos = "ideal_gas"`` takes the stiffness k = c² of the scene's Tait sound speed c, the same
    linearised sound speed; both EOS then have the same acoustic time-step bound.
    """
    with open(builtin_scene_path("dam_break"), "rb") as fh:
        data = tomllib.load(fh)
    s = float(data["fluid"]["spacing"] if spacing is None else spacing)
    block = data["fluid"]["block"][0]
    lower, upper = block["lower"], block["upper"]
    size = [_whole_layers(hi - lo, s) for lo, hi in zip(lower, upper, strict=True)]
    depth = _whole_layers(data["domain"]["upper"][2] - data["domain"]["lower"][2], s)
    size[2] = depth
    block_upper = [lo + d for lo, d in zip(lower, size, strict=True)]
    domain_upper = [*data["domain"]["upper"][:2], data["domain"]["lower"][2] + depth]
    fluid: dict[str, Any] = {
        "eos": eos,
        "spacing": s,
        "block": [block | {"upper": block_upper}],
        "solver": solver,
    }
    if eos == "ideal_gas":
        fluid["stiffness"] = float(data["fluid"].get("sound_speed", 20.0)) ** 2
    simulation: dict[str, Any] = {"fps": FRONT_FPS}
    if cfl is not None:
        simulation["cfl"] = cfl
    if time_step is not None:
        simulation["time_step"] = time_step
    domain: dict[str, Any] = {"upper": domain_upper}
    if no_slip != "none":
        domain["no_slip"] = no_slip
    return deep_merge(data, {"simulation": simulation, "fluid": fluid, "domain": domain})


def hydrostatic_scene(
    spacing: float,
    cfl: float = 0.4,
    eos: str = "tait",
    *,
    width: float = 0.1,
    height: float = 0.3,
    depth: float = 0.06,
    sound_speed: float = 25.0,
    gradient_correction: str = "none",
    solver: str = "wcsph",
) -> dict:
    """A column ``width × height × depth`` [m] (each rounded to whole lattice layers) filling
    the bottom of a closed box 1.3 × as tall, water-like (μ = 0.01 Pa·s as the dam break),
    Tait with c or ideal gas with k = c² (or ``solver = "dfsph"``, incompressible);
    ``gradient_correction`` is ``[fluid].gradient_correction``."""
    width, height, depth = (_whole_layers(v, spacing) for v in (width, height, depth))
    return {
        "name": "hydrostatic_column",
        "simulation": {"fps": HYDROSTATIC_FPS, "cfl": cfl},
        "domain": {
            "lower": [0.0, 0.0, 0.0],
            "upper": [width, 1.3 * height, depth],
            "walls": "box",
            "restitution": 0.0,
        },
        "fluid": {
            "spacing": spacing,
            "viscosity": 0.01,
            "eos": eos,
            "solver": solver,
            "sound_speed": sound_speed,
            "stiffness": sound_speed**2,
            **({"gradient_correction": gradient_correction} if gradient_correction != "none" else {}),
            "block": [{"shape": "box", "lower": [0.0, 0.0, 0.0], "upper": [width, height, depth]}],
        },
    }


def study_simulation(scene: dict, device: str) -> Simulation:
    """A :class:`Simulation` of a scene dict (as :func:`dam_break_scene` builds) on ``device``."""
    return Simulation(Scene(load_scene_config(scene)), device=device)


def sync_device(device: str) -> None:
    """Wait for ``device``: a wall time read before this would stop before a CUDA launch ends."""
    wp.synchronize_device(device)


def warm_up_kernels(device: str, eos_choices: Iterable[str]) -> None:
    """Compile/load every kernel the timed runs use, on a coarse copy of each scene."""
    for eos in eos_choices:
        for scene in (dam_break_scene(0.04, 0.5, eos), hydrostatic_scene(0.04, 0.5, eos)):
            sim = study_simulation(scene, device)
            sim.advance_frame()
    sync_device(device)


def dt_mode(sim: Simulation) -> str:
    """``"adaptive"`` or ``"fixed"``: how a run chose its time step, for the report's dt column."""
    return "adaptive" if sim.features.adaptive else "fixed"
