"""The pass registry: the one list of what a simulation runs.

Each :class:`PassSpec` says which kernel it launches, when a scene enables it (from the
:class:`~warp_erosion.model.features.Features`), why (for ``--plan``) and how it launches on a
:class:`~warp_erosion.passes.workspace.Workspace`. :data:`STAGES` orders them into the stages
of a run. The time loop runs the stages from this table, the CUDA graph captures what it runs,
and :func:`plan` reads the same table, so the plan cannot drift from what runs.

Adding a pass: a kernel, a ``PassSpec`` in the module of its kind (sph.py, erosion.py,
frame.py) and its name in a stage of :data:`STAGES`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from ..model.features import Features


def _never_fused(features: Features) -> str | None:
    return None


@dataclass(frozen=True)
class PassSpec:
    """One pass. ``launch(ws)`` runs it; ``fused_into(features)`` names the kernel that does
    its work instead (it then launches nothing of its own); ``why(sim)`` / ``why_not(sim)``
    say why it runs or is left out."""

    name: str
    kernel: str
    enabled: Callable[[Features], bool]
    why: Callable[[object], str]
    launch: Callable[[object], None] | None
    why_not: Callable[[object], str] = lambda sim: ""
    fused_into: Callable[[Features], str | None] = _never_fused
    prepare: Callable[[object], None] | None = None
    """Allocates what the pass keeps on the workspace, before anything is captured in a graph."""


@dataclass(frozen=True)
class Pass:
    """One entry of a plan (:func:`plan`): ``stage`` is one of :data:`STAGES`; ``fused``: the
    pass runs inside another pass's kernel (``kernel``), not as a launch of its own;
    ``when``: a run-time condition within its stage ("" if none)."""

    name: str
    stage: str
    kernel: str
    enabled: bool
    reason: str
    fused: bool = False
    when: str = ""


@dataclass(frozen=True)
class Entry:
    """A pass in a stage, with an optional run-time condition (a :data:`CONDITIONS` key)."""

    name: str
    when: str = ""


CONDITIONS: dict[str, tuple[str, Callable[[object], bool]]] = {
    "erosion_due": ("every erosion interval", lambda ws: ws.erosion_dt > 0.0),
    "detached": ("in a frame where samples detached", lambda ws: ws.detached > 0),
}
"""Run-time conditions of stage entries: (what --plan says, test on the workspace)."""

STAGES: dict[str, tuple[Entry, ...]] = {
    "setup": tuple(
        Entry(n)
        for n in (
            "neighbour_grid",
            "boundary_volume",
            "exposure",
            "gather",
            "density_pressure",
            "fluid_forces",
            "surface_tension",
        )
    ),
    "frame start": (Entry("reorder"), Entry("neighbour_grid")),
    "step": (
        Entry("xsph"),
        Entry("integrate_positions"),
        Entry("walls"),
        Entry("neighbour_grid"),
        Entry("gather"),
        Entry("density_pressure"),
        Entry("fluid_forces"),
        Entry("surface_tension"),
        Entry("integrate_velocities"),
        Entry("erosion", when="erosion_due"),
    ),
    "frame end": (
        Entry("erosion_flush", when="erosion_due"),
        Entry("detach"),
        Entry("boundary_volume", when="detached"),
        Entry("gather", when="detached"),
        Entry("density_pressure", when="detached"),
        Entry("exposure"),
    ),
    "check": (Entry("stability_check"),),
}
"""The stages of a run in order: "setup" once; each frame "frame start", ``steps_per_frame``
× "step", "frame end"; "check" every ``check_interval`` steps and at the end of each frame."""


def registry() -> dict[str, PassSpec]:
    """Every pass, by name (the pass modules, collected once)."""
    from . import erosion, frame, sph

    specs = [*sph.PASSES, *erosion.PASSES, *frame.PASSES]
    table = {s.name: s for s in specs}
    if len(table) != len(specs):
        raise RuntimeError("two passes share a name")
    missing = {e.name for entries in STAGES.values() for e in entries} - set(table)
    if missing:
        raise RuntimeError(f"stages name passes that do not exist: {sorted(missing)}")
    return table


def stage_passes(stage: str, features: Features, extra: Callable[[str], bool] = lambda name: True):
    """The (spec, condition) pairs that launch in ``stage`` for ``features``, in order:
    enabled, not fused, and allowed by ``extra(name)`` (the time loop's own switches)."""
    table = registry()
    out = []
    for entry in STAGES[stage]:
        spec = table[entry.name]
        if spec.launch is None or not spec.enabled(features) or spec.fused_into(features):
            continue
        if not extra(spec.name):
            continue
        out.append((spec, CONDITIONS[entry.when][1] if entry.when else None))
    return tuple(out)


def plan(sim, extra: Callable[[str], bool] = lambda name: True) -> list[Pass]:
    """Every entry of every stage for ``sim``: whether it runs, and why (or why not)."""
    table = registry()
    features = sim.features
    out = []
    for stage, entries in STAGES.items():
        for entry in entries:
            spec = table[entry.name]
            enabled = spec.enabled(features) and extra(spec.name)
            fused_into = spec.fused_into(features) if enabled else None
            reason = spec.why(sim) if enabled else spec.why_not(sim)
            when = CONDITIONS[entry.when][0] if entry.when else ""
            out.append(
                Pass(
                    spec.name,
                    stage,
                    fused_into or spec.kernel,
                    enabled,
                    reason,
                    fused=fused_into is not None or spec.launch is None,
                    when=when,
                )
            )
    return out
