"""The accuracy study's figure: error against wall time on log-log axes, one panel per case
(docs/images/accuracy_<device>.png; matplotlib, the ``study`` extra). The tables are report.py's."""

from __future__ import annotations

import math
from pathlib import Path


def plot_accuracy(results: dict[str, list[dict]], path: Path, title: str) -> bool:
    """Log-log error against wall time, one panel per case, Pareto fronts as dashed steps.
    Returns False (and writes nothing) when matplotlib is not installed."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    from matplotlib.ticker import FormatStrFormatter, LogLocator, NullFormatter

    fig, axes = plt.subplots(2, 2, figsize=(13, 9.5))
    panels = (
        ("dam_break", "error", "pareto", "dam break: MAE of Z = x_front/a against Martin & Moyce"),
        ("dam_break", "self_error", "pareto_self", "dam break: mean |Z - Z_finest| (numerical error)"),
        ("hydrostatic", "error", "pareto", "hydrostatic column: pressure L2 relative error"),
        ("sampling", "error", "pareto", "surface sampling (bunny): TV distance of triangle counts"),
    )
    for ax, (case, key, flag, label) in zip(axes.ravel(), panels, strict=True):
        rows = [
            r
            for r in results[case]
            # A log axis shows positive values only: an error of exactly 0 (a run that is its
            # own reference) or a wall time of 0 would leave it no range.
            if r.get(key, math.nan) > 0
            and math.isfinite(r[key])
            and r["wall_s"] > 0
            and not r.get("reference")
        ]
        if not rows:  # nothing to place on log axes (one spacing has no self-error, say)
            ax.text(
                0.5, 0.5, "no runs with a positive error", ha="center", va="center", transform=ax.transAxes
            )
            ax.set_title(label, fontsize=10)
            ax.set_axis_off()
            continue
        if case == "sampling":
            styles = {"random": ("tab:blue", "o"), "blue_noise": ("tab:orange", "D")}
            for method, (colour, marker) in styles.items():
                pts = sorted((r["wall_s"], r["error"], r["count"]) for r in rows if r["method"] == method)
                if not pts:
                    continue
                ax.plot(
                    [p[0] for p in pts],
                    [p[1] for p in pts],
                    marker=marker,
                    color=colour,
                    lw=0.8,
                    label=method,
                )
                for t, e, n in pts:
                    ax.annotate(f"N={n:.0e}", (t, e), fontsize=7, xytext=(4, 2), textcoords="offset points")
            exp = sorted((r["wall_s"], r["expected"]) for r in rows if r["method"] == "random")
            ax.plot(
                [e[0] for e in exp], [e[1] for e in exp], ":", color="grey", label="expected, ideal iid draws"
            )
        else:
            spacings = sorted({r["spacing"] for r in results[case]}, reverse=True)
            colours = {sp: plt.cm.viridis(i / max(1, len(spacings) - 1)) for i, sp in enumerate(spacings)}
            markers = {"tait": "o", "ideal_gas": "s"}  # WCSPH by its EOS; DFSPH has none
            for r in rows:
                marker = "^" if r.get("solver") == "dfsph" else markers.get(r["eos"], "s")
                ax.scatter(r["wall_s"], r[key], color=colours[r["spacing"]], marker=marker, s=36, zorder=3)
                ax.annotate(
                    f"{r['cfl']:g}",
                    (r["wall_s"], r[key]),
                    fontsize=7,
                    xytext=(3, 3),
                    textcoords="offset points",
                )
            for sp in spacings:
                ax.scatter([], [], color=colours[sp], marker="o", label=f"spacing {sp:.3g} m")
            ax.scatter([], [], facecolors="none", edgecolors="k", marker="o", label="tait (labels: cfl)")
            ax.scatter([], [], facecolors="none", edgecolors="k", marker="s", label="ideal_gas, k = c²")
            if any(r.get("solver") == "dfsph" for r in rows):
                ax.scatter([], [], facecolors="none", edgecolors="k", marker="^", label="DFSPH")
        front = sorted((r["wall_s"], r[key]) for r in rows if r.get(flag))
        if front:
            fx, fy = zip(*front, strict=True)
            ax.step(fx, fy, "--", where="post", color="crimson", lw=1, label="Pareto front")
        ax.set_xscale("log")
        ax.set_yscale("log")
        for axis, (lo, hi) in ((ax.xaxis, ax.get_xlim()), (ax.yaxis, ax.get_ylim())):
            # Label the minor ticks of a short axis (within ~1.5 decades), where few majors show.
            short = 0 < lo < hi and math.log10(hi / lo) < 1.5
            axis.set_minor_locator(LogLocator(subs=(2, 5) if short else (2, 3, 5)))
            axis.set_minor_formatter(FormatStrFormatter("%g") if short else NullFormatter())
        ax.set_xlabel("wall time [s]")
        ax.set_ylabel(key.replace("_", " "))
        ax.set_title(label, fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True
