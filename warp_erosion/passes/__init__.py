"""The pipeline as data: every pass in the order it runs, and the plan read from that list."""

from .registry import (
    CONDITIONS,
    STAGE_NAMES,
    Pass,
    PassSpec,
    pipeline,
    plan,
    registry,
    stage_passes,
    verlet_in_force_kernel,
)
from .workspace import Workspace, default_list_capacity

__all__ = [
    "CONDITIONS",
    "STAGE_NAMES",
    "Pass",
    "PassSpec",
    "Workspace",
    "default_list_capacity",
    "pipeline",
    "plan",
    "registry",
    "stage_passes",
    "verlet_in_force_kernel",
]
