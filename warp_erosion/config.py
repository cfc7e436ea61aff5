"""Scene configuration: typed dataclasses and one generic TOML → dataclass converter.

Every field carries its documentation, unit and limits in ``metadata`` (see :func:`param`), so
the scene-file reference in docs/ is generated from this module and cannot drift from it.
The converter rejects unknown keys with the full key path and a "did you mean", and every
wrong type or out-of-range value gives one line naming the key, the value and what was
expected (:class:`SceneError`).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from .errors import InputError

Vec3 = tuple[float, float, float]


class SceneError(InputError):
    """A scene file or scene object is invalid; the message names the key and the value."""


def param(
    default: Any = dataclasses.MISSING,
    doc: str = "",
    unit: str = "",
    *,
    gt=None,
    ge=None,
    le=None,
    factory=None,
) -> Any:
    """A config field with its documentation, unit and numeric limits (``gt``, ``ge``, ``le``)."""
    meta = {"doc": doc, "unit": unit, "gt": gt, "ge": ge, "le": le}
    if factory is not None:
        return field(default_factory=factory, metadata=meta)
    return field(default=default, metadata=meta)


# --------------------------------------------------------------------------------------------
# Schema
# --------------------------------------------------------------------------------------------


@dataclass
class SimulationConfig:
    """``[simulation]``: time stepping and global forces."""

    frames: int = param(60, "Number of output frames to simulate.", "", gt=0)
    fps: float = param(30.0, "Output frames per second of simulated time.", "1/s", gt=0)
    time_step: float | Literal["auto"] = param(
        "auto",
        'Integration time step, or "auto" for the largest step the stability limits allow '
        "(`cfl` times the acoustic limit, and the force, viscous and surface-tension limits; "
        "docs/physics.md §11). A fixed step is rounded down so that a whole number of steps fits "
        "in one frame.",
        "s",
        gt=0,
    )
    cfl: float = param(0.4, "Safety factor applied to the stability limits.", "", gt=0, le=1.0)
    gravity: Vec3 = param((0.0, -9.81, 0.0), "Gravitational acceleration (Y is up).", "m/s²")
    max_speed: float = param(
        100.0, "A fluid particle faster than this stops the run as a blow-up.", "m/s", gt=0
    )
    strict: bool = param(
        False, "Refuse (rather than warn about) a fixed time step above the stability bound."
    )


@dataclass
class DomainConfig:
    """``[domain]``: the simulation box and its walls."""

    lower: Vec3 = param((0.0, 0.0, 0.0), "Lower corner of the domain box.", "m")
    upper: Vec3 = param((1.0, 1.0, 1.0), "Upper corner of the domain box.", "m")
    walls: Literal["box", "floor", "none"] = param(
        "box",
        "Which walls confine the fluid: all six faces of the box, only the floor "
        "(y = lower.y), or none (no wall kernel is launched).",
    )
    restitution: float = param(
        0.2, "Fraction of the normal velocity kept when a particle hits a wall.", "", ge=0, le=1
    )


@dataclass
class FluidBlock:
    """``[[fluid.block]]``: a region filled with fluid particles on a cubic lattice."""

    shape: Literal["box", "sphere", "mesh"] = param(
        "box", 'Shape of the region; "mesh" fills a closed mesh (the paper\'s Fig. 6).'
    )
    lower: Vec3 | None = param(None, 'Lower corner (shape = "box").', "m")
    upper: Vec3 | None = param(None, 'Upper corner (shape = "box").', "m")
    center: Vec3 | None = param(None, 'Centre (shape = "sphere").', "m")
    radius: float | None = param(None, 'Radius (shape = "sphere").', "m", gt=0)
    mesh: str = param("", 'Built-in mesh name or mesh file (shape = "mesh").')
    scale: float | Vec3 = param(1.0, 'Scale of the mesh (shape = "mesh").')
    rotation: Vec3 = param((0.0, 0.0, 0.0), 'Euler XYZ rotation of the mesh (shape = "mesh").', "degrees")
    translation: Vec3 = param((0.0, 0.0, 0.0), 'Translation of the mesh (shape = "mesh").', "m")
    velocity: Vec3 = param((0.0, 0.0, 0.0), "Initial velocity of every particle in the block.", "m/s")


@dataclass
class FluidConfig:
    """``[fluid]``: the fluid material (one per scene) and where it starts."""

    rest_density: float = param(1000.0, "Rest density ρ0.", "kg/m³", ge=1e-3, le=1e6)
    spacing: float = param(0.02, "Initial particle spacing of the fluid lattice.", "m", gt=0, le=100.0)
    smoothing_ratio: float = param(
        2.0,
        "Support radius h of the SPH kernels divided by the particle spacing (1.2–4 is the "
        "useful range: ~5 to ~270 neighbours).",
        "",
        ge=0.5,
        le=8.0,
    )
    viscosity: float = param(0.05, "Dynamic viscosity μ (water: 1e-3).", "Pa·s", ge=0)
    artificial_viscosity: float = param(
        0.05,
        "Monaghan (1992) artificial viscosity α, scaled by the sound speed; damps the acoustic "
        "noise of weakly compressible SPH (0 compiles it out).",
        "",
        ge=0,
    )
    surface_tension: float = param(
        0.0, "Surface-tension coefficient σ; 0 launches no surface-tension kernel.", "N/m", ge=0
    )
    surface_threshold: float = param(
        0.5,
        "Colour-field gradient |n|·h below which a particle counts as interior and gets no "
        "surface tension (the paper's threshold, made dimensionless by h).",
        "",
        ge=0,
    )
    eos: Literal["tait", "ideal_gas"] = param(
        "tait",
        'Equation of state: "tait" p = B((ρ/ρ0)^7 - 1), B = ρ0 c²/7 (Becker & Teschner 2007), '
        'or the paper\'s "ideal_gas" p = k(ρ - ρ0) - p0.',
    )
    sound_speed: float = param(
        20.0,
        "Numerical speed of sound c of the Tait EOS (c ≥ 10 v_max gives ~1% compression).",
        "m/s",
        gt=0,
    )
    stiffness: float = param(400.0, "Gas constant k of the ideal-gas EOS.", "m²/s²", gt=0)
    rest_pressure: float = param(0.0, "Rest pressure p0 of the ideal-gas EOS.", "Pa")
    xsph: float = param(
        0.0,
        "XSPH velocity smoothing ε (Monaghan 1989): particles move with v + ε Σ m_j/ρ̄ (v_j - v_i) W; "
        "0.01–0.5 calms water-like fluids.",
        "",
        ge=0,
        le=1,
    )
    clamp_negative_pressure: bool = param(
        True, "Clamp p ≥ 0 against tensile instability (particle clumping at free surfaces)."
    )
    block: list[FluidBlock] = param(
        doc="Regions filled with fluid at the start (`[[fluid.block]]` tables).", factory=list
    )

    @property
    def smoothing_length(self) -> float:
        """Support radius h [m] of every SPH kernel."""
        return self.smoothing_ratio * self.spacing


@dataclass
class SolidConfig:
    """``[[solid]]``: an object sampled into solid particles, optionally erodible."""

    mesh: str = param(
        "",
        "Built-in mesh name (bunny, sphere, box, torus, cylinder, cone) or a mesh file (OBJ, STL, PLY, GLB, "
        "USD; `file.usd:/prim/path` picks one prim).",
    )
    name: str = param("", "Name of the object in outputs (default: the mesh name).")
    scale: float | Vec3 = param(1.0, "Uniform or per-axis scale, applied first.", "")
    rotation: Vec3 = param((0.0, 0.0, 0.0), "Euler XYZ rotation, applied after scaling.", "degrees")
    translation: Vec3 = param((0.0, 0.0, 0.0), "Translation, applied last.", "m")
    sampling: Literal["volume", "surface"] = param(
        "volume",
        '"volume": a lattice filling the (watertight) mesh, so erosion can dig in; '
        '"surface": one layer of area-weighted surface samples.',
    )
    spacing: float | None = param(None, "Sample spacing (default: [fluid].spacing).", "m", gt=0)
    erosion_rate: float = param(
        0.0,
        "k of the excess-shear-stress law d(remaining)/dt = -k (τ - τ_c): the fraction of a "
        "sample removed per second per pascal of excess stress. 0 makes the object hard and "
        "launches no erosion kernel.",
        "1/(Pa·s)",
        ge=0,
    )
    critical_stress: float = param(
        0.05, "τ_c: shear stress below which the fluid does not erode the object.", "Pa", ge=0
    )
    hardening: float = param(
        0.0, "Increase of τ_c with depth below the mesh surface (harder inside).", "Pa/m", ge=0
    )
    seed: int = param(0, "Seed of the surface sampler.", "", ge=0)

    @property
    def label(self) -> str:
        return self.name or Path(self.mesh.split(":")[0]).stem or "solid"


@dataclass
class OutputConfig:
    """``[output]``: what the run writes."""

    directory: str = param("output", "Directory for every output file (relative to the working directory).")
    usd: str = param(
        "",
        'USD cache file name inside the output directory (e.g. "scene.usdc"; .usda for '
        "text); empty writes none.",
    )
    state: bool = param(True, "Write the full particle state of each frame as NPZ (frames/).")
    ply: bool = param(False, "Write each solid's initial samples as a PLY point cloud.")


@dataclass
class RenderConfig:
    """``[render]``: point-splat images of the fluid and the solids (none unless asked)."""

    images: bool = param(False, "Write a PNG of each frame (renders/); false compiles no splat kernel.")
    animation: str = param("", "Also write an animated GIF of all frames (file name); empty: none.")
    width: int = param(640, "Image width.", "px", gt=0)
    height: int = param(480, "Image height.", "px", gt=0)
    eye: Vec3 | None = param(None, "Camera position (default: in front of and above the domain).", "m")
    target: Vec3 | None = param(None, "Point the camera looks at (default: the domain centre).", "m")
    fov: float = param(40.0, "Vertical field of view.", "degrees", gt=0, le=170)
    light: Vec3 = param((0.3, 0.8, 0.5), "Direction towards the light (world space).")
    surface_splats: int = param(
        0,
        "Extra splats per fluid surface particle, placed on the colour-field iso-surface so a "
        "coarse fluid renders closed (rendering only; never fed back). 0: none.",
        "",
        ge=0,
        le=16,
    )
    color_by: Literal["phase", "density", "speed", "erosion"] = param(
        "phase",
        'Colour of the splats: by phase (water/solid), by density, by speed, or "erosion" '
        "(solid samples from intact to used up, fluid by phase).",
    )


@dataclass
class SceneConfig:
    """A whole scene file."""

    name: str = param("scene", "Name of the scene, used for output file names.")
    simulation: SimulationConfig = param(doc="Time stepping.", factory=SimulationConfig)
    domain: DomainConfig = param(doc="Domain box and walls.", factory=DomainConfig)
    fluid: FluidConfig = param(doc="Fluid material and initial blocks.", factory=FluidConfig)
    solid: list[SolidConfig] = param(doc="Solid objects (`[[solid]]` tables).", factory=list)
    output: OutputConfig = param(doc="Output files.", factory=OutputConfig)
    render: RenderConfig = param(doc="Rendered images.", factory=RenderConfig)


# --------------------------------------------------------------------------------------------
# Generic conversion
# --------------------------------------------------------------------------------------------


def _fmt(value: Any) -> str:
    if not isinstance(value, str):
        return repr(value)
    if value.isprintable():
        return f'"{value}"'
    return repr(value)  # escapes line breaks and other control characters


def _key_name(key: Any) -> str:
    # Empty, blank-edged or unprintable keys are shown quoted, so the message still names them.
    plain = isinstance(key, str) and key and key.isprintable() and key.strip() == key
    return key if plain else repr(key)


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if tp is float:
        return "a number"
    if tp is int:
        return "an integer"
    if tp is bool:
        return "true or false"
    if tp is str:
        return "a string"
    if origin is Literal:
        return "one of " + ", ".join(_fmt(a) for a in typing.get_args(tp))
    if origin is tuple:
        return f"a list of {len(typing.get_args(tp))} numbers"
    if origin is list:
        return "a list of tables"
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in typing.get_args(tp) if a is not type(None))
    if dataclasses.is_dataclass(tp):
        return "a table"
    return str(tp)


def _convert(value: Any, tp: Any, path: str, meta: dict) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        errors = []
        for option in typing.get_args(tp):
            if option is type(None):
                continue
            try:
                return _convert(value, option, path, meta)
            except SceneError as exc:
                errors.append(exc)
        raise SceneError(f"{path} = {_fmt(value)}: expected {_type_name(tp)}")
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise SceneError(f"{path}: expected a table, got {_fmt(value)}")
        return from_dict(tp, value, path)
    if origin is list:
        (item_tp,) = typing.get_args(tp)
        if isinstance(value, dict):
            value = [value]
        if not isinstance(value, list):
            raise SceneError(f"{path}: expected {_type_name(tp)}, got {_fmt(value)}")
        return [_convert(v, item_tp, f"{path}[{k}]", meta) for k, v in enumerate(value)]
    if origin is Literal:
        choices = typing.get_args(tp)
        if value not in choices:
            hint = ""
            if isinstance(value, str):
                close = difflib.get_close_matches(value, [str(c) for c in choices], n=1)
                hint = f' (did you mean "{close[0]}"?)' if close else ""
            raise SceneError(f"{path} = {_fmt(value)}: expected {_type_name(tp)}{hint}")
        return value
    if origin is tuple:
        n = len(typing.get_args(tp))
        if (
            not isinstance(value, (list, tuple))
            or len(value) != n
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
        ):
            raise SceneError(f"{path} = {_fmt(value)}: expected {_type_name(tp)}")
        out = tuple(float(v) for v in value)
        if not all(math.isfinite(v) for v in out):
            raise SceneError(f"{path} = {_fmt(value)}: expected finite numbers")
        return out
    if tp is bool:
        if not isinstance(value, bool):
            raise SceneError(f"{path} = {_fmt(value)}: expected true or false")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise SceneError(f"{path} = {_fmt(value)}: expected an integer")
        _check_limits(value, path, meta)
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SceneError(f"{path} = {_fmt(value)}: expected a number")
        value = float(value)
        if not math.isfinite(value):
            raise SceneError(f"{path} = {_fmt(value)}: expected a finite number")
        _check_limits(value, path, meta)
        return value
    if tp is str:
        if not isinstance(value, str):
            raise SceneError(f"{path} = {_fmt(value)}: expected a string")
        return value
    raise TypeError(f"unsupported config type {tp!r} at {path}")  # a bug in the schema, not input


def _check_limits(value: float, path: str, meta: dict) -> None:
    gt, ge, le = meta.get("gt"), meta.get("ge"), meta.get("le")
    if gt is not None and not value > gt:
        raise SceneError(f"{path} = {_fmt(value)}: expected a value > {gt}")
    if ge is not None and not value >= ge:
        raise SceneError(f"{path} = {_fmt(value)}: expected a value ≥ {ge}")
    if le is not None and not value <= le:
        raise SceneError(f"{path} = {_fmt(value)}: expected a value ≤ {le}")


def _key_path(parent: str, key: str, tp: Any) -> str:
    """``[fluid].viscosity`` style paths; nested tables become ``[fluid.block][0]``."""
    if not parent:
        return f"[{key}]" if dataclasses.is_dataclass(tp) or typing.get_origin(tp) is list else key
    if (
        parent.startswith("[")
        and parent.endswith("]")
        and (dataclasses.is_dataclass(tp) or typing.get_origin(tp) is list)
    ):
        return f"{parent[:-1]}.{key}]"
    return f"{parent}.{key}"


def from_dict(cls: type, data: dict, path: str = "") -> Any:
    """Build the dataclass ``cls`` from a TOML table, checking every key and value."""
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in data:
        if key not in fields:
            close = difflib.get_close_matches(key, list(fields), n=1) if isinstance(key, str) else []
            hint = f' (did you mean "{close[0]}"?)' if close else ""
            where = _key_path(path, _key_name(key), None)
            valid = ", ".join(fields)
            raise SceneError(f"{where}: unknown key{hint}; valid keys here: {valid}")
    kwargs = {}
    for name, f in fields.items():
        if name in data:
            kwargs[name] = _convert(
                data[name], hints[name], _key_path(path, name, hints[name]), dict(f.metadata)
            )
    obj = cls(**kwargs)
    check = getattr(obj, "_validate", None)
    if check is not None:
        check(path)
    return obj


def _validate_block(self: FluidBlock, path: str) -> None:
    if self.shape == "box":
        if self.lower is None or self.upper is None:
            raise SceneError(f"{path}: a box block needs both `lower` and `upper`")
        for axis, (lo, hi) in enumerate(zip(self.lower, self.upper, strict=True)):
            if not lo < hi:
                raise SceneError(
                    f"{path}.upper = {list(self.upper)}: must exceed lower = {list(self.lower)} "
                    f"on every axis (axis {'xyz'[axis]})"
                )
    elif self.shape == "sphere":
        if self.center is None or self.radius is None:
            raise SceneError(f"{path}: a sphere block needs both `center` and `radius`")
    else:
        if not self.mesh:
            raise SceneError(f"{path}: a mesh block needs `mesh` (a built-in name or a file)")
        _check_scale(self.scale, f"{path}.scale")


def _validate_solid(self: SolidConfig, path: str) -> None:
    if not self.mesh:
        raise SceneError(
            f"{path}.mesh: missing; name a built-in mesh ({', '.join(_builtin_meshes())}) or a mesh file"
        )
    _check_scale(self.scale, f"{path}.scale")


def _builtin_meshes() -> tuple[str, ...]:
    from .mesh import BUILTIN_MESHES

    return BUILTIN_MESHES


def _check_scale(scale, path: str) -> None:
    if not isinstance(scale, tuple) and not scale > 0:
        raise SceneError(f"{path} = {scale!r}: expected a value > 0")
    if isinstance(scale, tuple) and not all(v != 0 for v in scale):
        raise SceneError(f"{path} = {list(scale)}: no component may be 0")


def _validate_domain(self: DomainConfig, path: str) -> None:
    extent = [hi - lo for lo, hi in zip(self.lower, self.upper, strict=True)]
    if not all(math.isfinite(e) for e in extent):
        raise SceneError(
            f"{path}.upper = {list(self.upper)}: the domain's extent from lower = "
            f"{list(self.lower)} overflows; use a domain of sensible size"
        )
    for axis, (lo, hi) in enumerate(zip(self.lower, self.upper, strict=True)):
        if not lo < hi:
            raise SceneError(
                f"{path}.upper = {list(self.upper)}: must exceed lower = {list(self.lower)} on "
                f"every axis (axis {'xyz'[axis]})"
            )


FluidBlock._validate = _validate_block  # type: ignore[attr-defined]
DomainConfig._validate = _validate_domain  # type: ignore[attr-defined]
SolidConfig._validate = _validate_solid  # type: ignore[attr-defined]


def _check_unique_names(config: SceneConfig) -> None:
    seen: dict[str, int] = {}
    for k, solid in enumerate(config.solid):
        if solid.label in seen:
            raise SceneError(
                f"[solid][{k}].name = {_fmt(solid.label)}: already used by [solid]"
                f"[{seen[solid.label]}]; give each object its own name"
            )
        seen[solid.label] = k


def config_to_dict(config: Any) -> Any:
    """A config dataclass as the TOML-like dict it would be read from (None fields left out)."""
    if dataclasses.is_dataclass(config):
        out = {}
        for f in dataclasses.fields(config):
            value = getattr(config, f.name)
            if value is not None:
                out[f.name] = config_to_dict(value)
        return out
    if isinstance(config, (list, tuple)):
        return [config_to_dict(v) for v in config]
    return config


def validate_config(config: SceneConfig) -> SceneConfig:
    """Check a config built in code exactly as a scene file would be checked: the same key
    paths, limits and messages. Returns a validated copy."""
    if not isinstance(config, SceneConfig):
        raise SceneError(f"expected a SceneConfig, got {type(config).__name__}")
    return load_scene_config(config_to_dict(config))


def load_scene_config(source: str | Path | dict) -> SceneConfig:
    """Read and validate a scene from a TOML file path or an already-parsed dict."""
    if isinstance(source, dict):
        data = source
    else:
        path = Path(source)
        shown = str(path) if len(str(path)) <= 200 else str(path)[:200] + "…"
        try:
            if path.is_dir():
                raise SceneError(f"scene file {shown!r} is a directory; give a .toml file")
            if not path.is_file():
                raise SceneError(f"scene file {shown!r} does not exist")
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except tomllib.TOMLDecodeError as exc:
            raise SceneError(f"{shown}: not valid TOML: {exc}") from None
        except UnicodeDecodeError:
            raise SceneError(f"{shown}: not a UTF-8 text file") from None
        except RecursionError:
            raise SceneError(f"{shown}: not valid TOML: arrays or tables nested too deeply") from None
        except OSError as exc:
            raise SceneError(f"scene file {shown!r}: {exc.strerror or exc}") from None
    config = from_dict(SceneConfig, data)
    if not config.fluid.block:
        raise SceneError("[fluid.block]: the scene has no fluid; add at least one [[fluid.block]]")
    _check_unique_names(config)
    return config
