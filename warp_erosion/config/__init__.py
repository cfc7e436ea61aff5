"""Scene configuration: typed dataclasses and one generic TOML → dataclass converter.

Every field carries its documentation, unit and limits in ``metadata`` (see :func:`param`), so
the scene-file reference in docs/ is generated from the schema and cannot drift from it. The
converter rejects unknown keys with the full key path and a "did you mean", and every wrong type
or out-of-range value gives one line naming the key, the value and what was expected
(:class:`SceneError`). Everything that can be decided from the scene alone is decided at load
time, so that a bad scene never costs a sampling pass or a simulation.

The package, in the order a scene passes through it:

- :mod:`.schema`: the dataclasses, one per TOML table, and :func:`param`;
- :mod:`.checks`: what a scene must pass beyond each value's type and limits (plain file names,
  float32 ranges, the quantities derived from several keys, render and output options), and
  :class:`SceneError`;
- :mod:`.convert`: TOML table → dataclass (:func:`from_dict`) and back (:func:`config_to_dict`);
- :mod:`.load`: reading scene files, built-in scene names, mesh paths (:func:`load_scene_config`).

Import from here: every name below is part of the package's surface.
"""

from ..mesh import TriangleMesh as TriangleMesh  # a field type of the schema, as warp_erosion.docs reads it
from .checks import (
    FLOAT32_MAX,
    MAX_ANIMATION_BYTES,
    MAX_IMAGE_PIXELS,
    MAX_NAME_LENGTH,
    PLAIN_NAME,
    TABLE_CHECKS,
    USD_SUFFIXES,
    SceneError,
    animation_suffixes,
    check_file_name,
    file_name_problem,
    fits_float32,
    format_value,
)
from .convert import config_to_dict, from_dict
from .load import builtin_scene_path, load_scene_config, scene_path, validate_config
from .schema import (
    MAX_IMAGE_SIDE,
    DomainConfig,
    EmitterConfig,
    ErosionConfig,
    FluidBlock,
    FluidConfig,
    KeyframeConfig,
    MotionConfig,
    OutputConfig,
    RenderConfig,
    SceneConfig,
    SimulationConfig,
    SinkConfig,
    SolidConfig,
    Vec3,
    param,
)

__all__ = [
    "FLOAT32_MAX",
    "MAX_ANIMATION_BYTES",
    "MAX_IMAGE_PIXELS",
    "MAX_IMAGE_SIDE",
    "MAX_NAME_LENGTH",
    "PLAIN_NAME",
    "TABLE_CHECKS",
    "USD_SUFFIXES",
    "DomainConfig",
    "EmitterConfig",
    "ErosionConfig",
    "FluidBlock",
    "FluidConfig",
    "KeyframeConfig",
    "MotionConfig",
    "OutputConfig",
    "RenderConfig",
    "SceneConfig",
    "SceneError",
    "SimulationConfig",
    "SinkConfig",
    "SolidConfig",
    "Vec3",
    "animation_suffixes",
    "builtin_scene_path",
    "check_file_name",
    "config_to_dict",
    "file_name_problem",
    "fits_float32",
    "format_value",
    "from_dict",
    "load_scene_config",
    "param",
    "scene_path",
    "validate_config",
]
