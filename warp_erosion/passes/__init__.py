"""The pipeline as data: every pass, the stages that order them, and the plan read from both."""

from .registry import CONDITIONS, STAGES, Entry, Pass, PassSpec, plan, registry, stage_passes
from .workspace import Workspace, default_list_capacity

__all__ = [
    "CONDITIONS",
    "STAGES",
    "Entry",
    "Pass",
    "PassSpec",
    "Workspace",
    "default_list_capacity",
    "plan",
    "registry",
    "stage_passes",
]
