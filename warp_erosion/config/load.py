"""Where a scene comes from: a TOML file, a built-in scene's name, a dict, or a config built in code.

Reading a file turns every way it can fail (missing, a folder, not UTF-8, not TOML, nested too
deeply) into one :class:`~.checks.SceneError` line naming the file. Mesh paths are resolved and
checked here, before anything is sampled: against the scene file's folder for a file (as DCC scene
formats resolve asset paths), against the working directory for a dict.
"""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

from ..mesh import MeshError, TriangleMesh, resolve_mesh_source
from .checks import SceneError, format_value
from .convert import config_to_dict, from_dict
from .schema import SceneConfig

__all__ = ["builtin_scene_path", "load_scene_config", "scene_path", "validate_config"]


def validate_config(config: SceneConfig) -> SceneConfig:
    """Check a config built in code exactly as a scene file would be checked: the same key
    paths, limits and messages. Returns a validated copy."""
    if not isinstance(config, SceneConfig):
        raise SceneError(f"expected a SceneConfig, got {type(config).__name__}")
    return load_scene_config(config_to_dict(config))


def _scene_dir() -> Path:
    # Installed as the package warp_erosion.scenes (pip install . and pip install -e . alike).
    from importlib.resources import files

    return Path(str(files("warp_erosion.scenes")))


def builtin_scene_path(name: str) -> Path:
    """Path of a scene shipped in ``scenes/`` by name (``"drop"`` → scenes/drop.toml)."""
    scene_dir = _scene_dir()
    path = scene_dir / f"{name}.toml"
    if "/" in name or "\\" in name or not path.is_file():
        names = sorted(p.stem for p in scene_dir.glob("*.toml"))
        raise SceneError(f"no built-in scene {name!r}; built-in scenes: {', '.join(names)}")
    return path


def scene_path(source: str | Path) -> Path:
    """The file a scene source names: a path as it is, or a built-in scene's file for a name
    without a suffix that is not a file here (``"bunny_erosion"``)."""
    path = Path(source)
    try:
        here = path.exists()
    except (OSError, ValueError):  # a name too long for the file system, a NUL byte
        return path  # reading it says what is wrong
    if not path.suffix and not here:
        return builtin_scene_path(str(source))
    return path


def _read_scene_file(path: Path) -> dict:
    shown = str(path) if len(str(path)) <= 200 else str(path)[:200] + "…"
    try:
        if path.is_dir():
            raise SceneError(f"scene file {shown!r} is a directory; give a .toml file")
        if not path.exists():
            raise SceneError(f"scene file {shown!r} does not exist")
        if not path.is_file():
            raise SceneError(
                f"scene file {shown!r} is not a regular file (a device, pipe or socket); give a .toml file"
            )
        text = path.read_text(encoding="utf-8")
        if not text.strip():
            raise SceneError(f"scene file {shown!r} is empty; expected a TOML scene with a [[fluid.block]]")
        return tomllib.loads(text)
    except SceneError:
        raise
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{shown}: not valid TOML: {exc}") from None
    except UnicodeDecodeError:
        raise SceneError(f"{shown}: not a UTF-8 text file") from None
    except RecursionError:
        raise SceneError(f"{shown}: not valid TOML: arrays or tables nested too deeply") from None
    except (OSError, ValueError) as exc:  # ValueError: a NUL byte in the path
        raise SceneError(f"scene file {shown!r}: {getattr(exc, 'strerror', None) or exc}") from None


def _resolve_meshes(config: SceneConfig, base: Path, rule: str, rewrite: bool) -> None:
    """Check that every mesh a scene names exists, resolving relative paths against ``base``;
    with ``rewrite`` the config keeps the absolute paths, so it means the same file wherever it
    is used from."""
    specs = [(f"[fluid.block][{k}]", b) for k, b in enumerate(config.fluid.block) if b.shape == "mesh"]
    specs += [(f"[solid][{k}]", s) for k, s in enumerate(config.solid)]
    for where, spec in specs:
        if isinstance(spec.mesh, TriangleMesh):
            continue
        try:
            resolved = resolve_mesh_source(spec.mesh, base, rule)
        except MeshError as exc:
            raise SceneError(f"{where}.mesh = {format_value(spec.mesh)}: {exc}") from None
        if rewrite:
            spec.mesh = resolved


def load_scene_config(source: str | Path | dict) -> SceneConfig:
    """Read and validate a scene from a TOML file path, a built-in scene name
    (``"bunny_erosion"``) or an already-parsed dict.

    Mesh paths in a scene file are resolved against the file's folder (as DCC scene formats
    resolve asset paths), absolute ones kept as they are; the config holds them resolved. A
    dict's relative mesh paths are resolved against the working directory, when the scene is
    built. Either way a mesh file that does not exist is refused here, naming the resolved path.
    """
    if isinstance(source, dict):
        config = from_dict(SceneConfig, source)
        _resolve_meshes(config, Path.cwd(), "the working directory", rewrite=False)
        return config
    path = scene_path(source)
    config = from_dict(SceneConfig, _read_scene_file(path))
    folder = Path(os.path.abspath(path)).parent  # lexically: "../scenes/x.toml" keeps no ".."
    _resolve_meshes(config, folder, f"the scene file's folder ({folder})", rewrite=True)
    return config
