"""Digests of the particle state of every shipped scene (and feature variants) after a few
frames on the CPU: a refactor that is meant to leave results unchanged must reproduce them bit
for bit (``tests/test_state_digests.py``).

``python tests/state_digests.py --write`` records the digests of the code as it stands, with the
CPU they were computed on; the test compares against that record on the same kind of CPU (LLVM
may vectorise Warp's CPU kernels differently for another instruction set).
"""

from __future__ import annotations

import copy
import json
import platform
import sys
import tomllib
from pathlib import Path

RECORD = Path(__file__).parent / "data" / "state_digests.json"
SCENES = Path(__file__).resolve().parents[1] / "scenes"
FRAMES = 3


def _scene(name: str, **overrides) -> dict:
    data = tomllib.loads((SCENES / f"{name}.toml").read_text())
    data = copy.deepcopy(data)
    for dotted, value in overrides.items():
        node = data
        *path, key = dotted.split(".")
        for part in path:
            node = node[int(part)] if part.isdigit() else node.setdefault(part, {})
        node[key] = value
    data.setdefault("output", {})["usd"] = ""
    return data


def cases() -> dict[str, dict]:
    """The scenes whose state is digested: the shipped ones, and variants that switch on the
    features no shipped scene has (XSPH, surface tension, ideal gas, floor/no walls, adaptive
    dt, fast erosion so that samples detach within the frames)."""
    shipped = {p.stem: _scene(p.stem) for p in sorted(SCENES.glob("*.toml"))}
    variants = {
        "drop+xsph+tension": _scene("drop", **{"fluid.xsph": 0.3, "fluid.surface_tension": 0.05}),
        "dam_break+ideal_gas+floor": _scene(
            "dam_break", **{"fluid.eos": "ideal_gas", "fluid.stiffness": 600.0, "domain.walls": "floor"}
        ),
        "dam_break+no_walls+fixed_dt": _scene(
            "dam_break", **{"domain.walls": "none", "simulation.time_step": 0.0004}
        ),
        "bunny+fast_erosion": _scene(
            "bunny_erosion",
            **{
                "solid.0.erosion_rate": 4000.0,
                "solid.0.critical_stress": 0.0,
                "fluid.block.0.lower": [0.55, 0.0, 0.0],
                "fluid.block.0.upper": [0.7, 0.3, 0.6],
                "fluid.block.0.velocity": [3.0, 0.0, 0.0],
            },
        ),
    }
    return shipped | variants


def digest(data: dict, device: str = "cpu", frames: int = FRAMES) -> str:
    import warp_erosion as we

    sim = we.Simulation(we.load_scene(data, device=device), device=device)
    sim.run(frames=frames)
    return sim.state_digest()[:24]


def machine() -> str:
    """The CPU the digests hold for: its model name (Linux), else the platform's processor."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


if __name__ == "__main__":
    if "--write" not in sys.argv:
        sys.exit("usage: python tests/state_digests.py --write")
    record = {"machine": machine(), "frames": FRAMES, "digests": {k: digest(v) for k, v in cases().items()}}
    RECORD.write_text(json.dumps(record, indent=1) + "\n")
    print(json.dumps(record, indent=1))
