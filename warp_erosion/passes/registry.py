"""The pass registry: the one list of what a simulation runs, in order.

Each :class:`PassSpec` says which kernel it launches, the stages it runs in (with a run-time
condition where it has one), when a scene enables it (from the
:class:`~warp_erosion.model.features.Features`), why (for ``--plan``) and how it launches on a
:class:`~warp_erosion.passes.workspace.Workspace`. :data:`PIPELINE` (pipeline.py) lists them in
the order they run; a stage runs, in that order, the passes that name it. The time loop, the
CUDA graphs it captures and :func:`plan` all read that one list, so the plan cannot drift from
what runs.

Adding a pass: a kernel, and a ``PassSpec`` at its place in :data:`PIPELINE`.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

from ..kernels.fields import SOLIDS
from ..model.features import Features

STAGE_NAMES = ("setup", "frame start", "step", "frame end", "check")
"""The stages of a run: "setup" once; each frame "frame start", ``steps_per_frame`` × "step",
"frame end"; "check" every ``check_interval`` steps and at the end of each frame."""

CONDITIONS: dict[str, tuple[str, Callable[[object], bool]]] = {
    "erosion_due": ("when erosion is due", lambda ws: ws.erosion_dt > 0.0),
    "detached": ("in a frame where samples detached", lambda ws: ws.detached > 0),
    "emitting": ("when an emitter is due", lambda ws: ws.sources is not None and ws.sources.due(ws.time)),
}
"""Run-time conditions of a pass within a stage: (what --plan says, test on the workspace)."""


def _never_fused(features: Features) -> str | None:
    return None


@dataclass(frozen=True)
class PassSpec:
    """One pass.

    ``stages``: the stages it runs in, each a name of :data:`STAGE_NAMES` or (name, condition
    of :data:`CONDITIONS`). ``launch(ws)`` runs it; ``fused_into(features)`` names the kernel
    that does its work instead (it then launches nothing of its own); ``why(sim)`` /
    ``why_not(sim)`` say why it runs or is left out. ``adds_acceleration``: a step pass that
    adds to a' after the force kernel, so Verlet's velocity update cannot be fused into it.
    """

    name: str
    stages: tuple
    kernel: str
    enabled: Callable[[Features], bool]
    why: Callable[[object], str]
    launch: Callable[[object], None] | None
    why_not: Callable[[object], str] = lambda sim: ""
    fused_into: Callable[[Features], str | None] = _never_fused
    prepare: Callable[[object], None] | None = None
    """Allocates what the pass keeps on the workspace, before anything is captured in a graph."""
    adds_acceleration: bool = False

    def condition(self, stage: str) -> str | None:
        """None if the pass is not in ``stage``; else its condition there ("" for none)."""
        for entry in self.stages:
            name, when = (entry, "") if isinstance(entry, str) else entry
            if name == stage:
                return when
        return None


@dataclass(frozen=True)
class Pass:
    """One entry of a plan (:func:`plan`): ``stage`` is one of :data:`STAGE_NAMES`; ``fused``:
    the pass runs inside another pass's kernel (``kernel``), not as a launch of its own;
    ``when``: a run-time condition within its stage ("" if none)."""

    name: str
    stage: str
    kernel: str
    enabled: bool
    reason: str
    fused: bool = False
    when: str = ""


@functools.cache
def pipeline() -> tuple[PassSpec, ...]:
    """Every pass in the order they run (pipeline.py), checked once."""
    from .pipeline import PIPELINE

    names = [s.name for s in PIPELINE]
    if len(set(names)) != len(names):
        raise RuntimeError("two passes share a name")
    for spec in PIPELINE:
        for entry in spec.stages:
            stage, when = (entry, "") if isinstance(entry, str) else entry
            if stage not in STAGE_NAMES or (when and when not in CONDITIONS):
                raise RuntimeError(f"pass {spec.name}: unknown stage or condition {entry!r}")
    return PIPELINE


def registry() -> dict[str, PassSpec]:
    """Every pass, by name."""
    return {s.name: s for s in pipeline()}


@functools.cache
def verlet_in_force_kernel(features: Features) -> bool:
    """True when no enabled step pass adds to a' after the force kernel: the force kernel then
    ends the Velocity Verlet step itself (v' = v + (a + a') dt/2). Cached per feature set: the
    force pass asks at every launch."""
    return not any(
        s.adds_acceleration and s.enabled(features) and s.condition("step") is not None for s in pipeline()
    )


@functools.cache
def field_uses(features: Features) -> frozenset[str]:
    """The uses of the conditional fields (``Field.needed_for``) that ``features`` have:
    ``"solids"`` with a solid sample (the samples' own fields, 52 B a particle), ``"xsph"``
    with XSPH, ``"velocity_update"`` where a' is kept apart from a (a step pass adds to it after
    the force kernel, or the DFSPH solver, which predicts velocities from it). The others are
    allocated empty: 76 B per particle in a plain fluid-only scene."""
    uses = {"xsph"} if features.xsph else set()
    if features.solids:
        uses.add(SOLIDS)
    if not verlet_in_force_kernel(features) or not features.wcsph:
        uses.add("velocity_update")
    return frozenset(uses)


def stage_passes(stage: str, features: Features, extra: Callable[[str], bool] = lambda name: True):
    """The (spec, condition) pairs that launch in ``stage`` for ``features``, in order:
    enabled, not fused, and allowed by ``extra(name)`` (the time loop's own switches)."""
    out = []
    for spec in pipeline():
        when = spec.condition(stage)
        if when is None or spec.launch is None or not spec.enabled(features):
            continue
        if spec.fused_into(features) or not extra(spec.name):
            continue
        out.append((spec, CONDITIONS[when][1] if when else None))
    return tuple(out)


def plan(sim, extra: Callable[[str], bool] = lambda name: True) -> list[Pass]:
    """Every pass of every stage for ``sim``: whether it runs, and why (or why not)."""
    features = sim.features
    out = []
    for stage in STAGE_NAMES:
        for spec in pipeline():
            when = spec.condition(stage)
            if when is None:
                continue
            enabled = spec.enabled(features) and extra(spec.name)
            fused_into = spec.fused_into(features) if enabled else None
            out.append(
                Pass(
                    spec.name,
                    stage,
                    fused_into or spec.kernel,
                    enabled,
                    spec.why(sim) if enabled else spec.why_not(sim),
                    fused=fused_into is not None or spec.launch is None,
                    when=CONDITIONS[when][0] if when else "",
                )
            )
    return out
