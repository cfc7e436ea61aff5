"""The river study: run a scene with emitters and sinks, record the mass budget every frame, and
plot the solid's intact mass and the fluid count against time (docs/rivers.md)::

    python -m warp_erosion.study.river                                  # scenes/river_rock.toml, CPU
    python -m warp_erosion.study.river --device cuda --seconds 30       # the 30 s run on a GPU
    python -m warp_erosion.study.river --plot docs/river_rows.json      # re-plot recorded rows

Writes ``<out>/river_rows.json`` (one row per frame: time, fluid count, intact mass, emitted and
sunk counts and mass, whether total = initial + emitted − sunk held exactly, wall time) and
``<out>/river_mass.png``.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

from PIL import Image, ImageDraw


def record(sim, t0: float) -> dict:
    b = sim.mass_budget()
    return {
        "frame": sim.frame,
        "t": sim.time,
        "fluid": sim.state.count(0),
        "intact": b.intact,
        "initial_solid": b.initial_solid,
        "emitted": b.emitted,
        "sunk": b.sunk,
        "emitted_count": b.emitted_count,
        "sunk_count": b.sunk_count,
        "dropped": b.dropped_count,
        "exact": b.total == b.initial + b.emitted - b.sunk,
        "wall": time.perf_counter() - t0,
        "max_speed": sim.max_speed,
    }


def run(scene: str, device: str, seconds: float | None, out: Path) -> list[dict]:
    import warp_erosion as we

    sim = we.Simulation(we.load_scene(scene, device=device), device=device)
    frames = (
        sim.config.simulation.frames if seconds is None else math.ceil(seconds * sim.config.simulation.fps)
    )
    t0 = time.perf_counter()
    rows = [record(sim, t0)]
    out.mkdir(parents=True, exist_ok=True)
    for _ in range(frames):
        sim.advance_frame()
        rows.append(record(sim, t0))
        if sim.frame % 30 == 0:
            (out / "river_rows.json").write_text(json.dumps(rows))
            r = rows[-1]
            print(
                f"t = {r['t']:.2f} s  fluid {r['fluid']}  intact {r['intact'] / r['initial_solid']:.3f}",
                flush=True,
            )
    (out / "river_rows.json").write_text(json.dumps(rows))
    return rows


def plot(rows: list[dict], path: Path, title: str) -> None:
    """Two panels over time: the intact fraction of the solid, and the fluid count (PIL only)."""
    w, h, pad = 900, 520, 60
    img = Image.new("RGB", (w, h), "white")
    d = ImageDraw.Draw(img)
    t = [r["t"] for r in rows]
    t_max = max(t[-1], 1e-9)
    panels = [
        ("intact mass / initial", [r["intact"] / r["initial_solid"] for r in rows], (176, 80, 40)),
        ("fluid particles", [float(r["fluid"]) for r in rows], (40, 100, 200)),
    ]
    panel_h = (h - 2 * pad) // 2
    for k, (label, ys, colour) in enumerate(panels):
        top = pad + k * panel_h + (10 if k else 0)
        bottom = top + panel_h - 30
        lo, hi = min(ys), max(ys)
        lo, hi = (lo - 0.05 * (hi - lo + 1e-12), hi + 0.05 * (hi - lo + 1e-12))
        d.rectangle([pad, top, w - pad, bottom], outline="black")

        def xy(ti, yi, lo=lo, hi=hi, top=top, bottom=bottom):
            return (pad + (w - 2 * pad) * ti / t_max, bottom - (bottom - top) * (yi - lo) / (hi - lo))

        d.line([xy(ti, yi) for ti, yi in zip(t, ys, strict=True)], fill=colour, width=2)
        for f in (0.0, 0.5, 1.0):
            v = lo + f * (hi - lo)
            y = xy(0, v)[1]
            d.text((4, y - 6), f"{v:.3g}", fill="black")
        d.text((pad + 6, top + 4), label, fill=colour)
    for f in range(6):
        x = pad + (w - 2 * pad) * f / 5
        d.text((x - 10, h - pad + 12), f"{t_max * f / 5:.3g} s", fill="black")
    d.text((pad, 18), title, fill="black")
    path.parent.mkdir(parents=True, exist_ok=True)
    img.save(path)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m warp_erosion.study.river", description=__doc__.split("\n\n")[0]
    )
    p.add_argument("--scene", default="river_rock")
    p.add_argument("--device", default="cpu")
    p.add_argument("--seconds", type=float, default=None, help="simulated time (default: the scene's frames)")
    p.add_argument("--output", type=Path, default=Path("output/river_study"))
    p.add_argument("--plot", type=Path, default=None, help="re-plot a recorded river_rows.json, run nothing")
    args = p.parse_args(argv)
    if args.plot is not None:
        rows = json.loads(args.plot.read_text())
        out = args.plot.with_name("river_mass.png")
    else:
        rows = run(args.scene, args.device, args.seconds, args.output)
        out = args.output / "river_mass.png"
    last = rows[-1]
    title = (
        f"{args.scene}: intact {last['intact'] / last['initial_solid']:.3f} of the rock after {last['t']:.3g} s; "
        f"emitted {last['emitted_count']}, sunk {last['sunk_count']}; budget exact in every frame: "
        f"{all(r['exact'] for r in rows)}"
    )
    plot(rows, out, title)
    print(title)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
