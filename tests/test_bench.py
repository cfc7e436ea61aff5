"""The benchmark harness prints one well-formed table and keeps one Markdown section per device.

No timing is asserted (the project forbids it): only the shape of the rows and what they say.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

from warp_erosion.bench import write_markdown

ROOT = Path(__file__).resolve().parent.parent
COLUMNS = ["group", "case", "particles", "ms", "per", "rate [1/s]", "ratio", "memory/particle", "notes"]


def _table_rows(text: str) -> tuple[list[str], list[list[str]]]:
    lines = [line for line in text.splitlines() if line.startswith("| ")]
    cells = [[c.strip() for c in line.strip().strip("|").split("|")] for line in lines]
    return cells[0], cells[1:]


def test_quick_solver_rows_are_well_formed(tmp_path):
    out = tmp_path / "performance.md"
    proc = subprocess.run(
        [sys.executable, "-m", "warp_erosion.bench", "--device", "cpu", "--quick", "--only", "solver"]
        + ["--markdown", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("| group ") == 1  # one table
    header, rows = _table_rows(proc.stdout)
    assert header == COLUMNS
    # on CPU without --full: the 1e4 and 1e5 standard cases, nearest cube numbers, 1e4 also under way
    assert [r[1] for r in rows] == ["standard 1e4", "standard 1e4, after 0.25 s of flow", "standard 1e5"]
    assert [int(r[2]) for r in rows] == [22**3, 22**3, 46**3]
    for group, _case, particles, ms, per, rate, ratio, memory, notes in rows:
        assert group == "solver" and per == "step" and ratio == "—"
        ms, rate = float(ms), float(rate)
        assert math.isfinite(ms) and ms > 0
        assert math.isclose(rate, int(particles) / (ms * 1e-3), rel_tol=0.01)
        bytes_pp, source = memory.split(" B ")
        assert source == "(arrays)" and float(bytes_pp) >= 92  # at least ParticleState's arrays
        assert "smoothing_ratio 2" in notes and "neighbours" in notes and "dt " in notes
    text = out.read_text(encoding="utf-8")
    assert text.startswith("# Performance")
    assert "- command: `python -m warp_erosion.bench --device cpu --quick --only solver --markdown" in text
    assert _table_rows(text)[1] == rows


def test_markdown_replaces_only_the_same_devices_section(tmp_path):
    path = tmp_path / "performance.md"
    path.write_text(
        "# Performance\n\nintro kept\n\n<!-- bench-section: NVIDIA H100 -->\n## NVIDIA H100\n\n"
        "| gpu table |\n<!-- /bench-section -->\n",
        encoding="utf-8",
    )
    write_markdown(path, "| first cpu table |", "cpu", "python -m warp_erosion.bench", groups=("solver",))
    write_markdown(path, "| second cpu table |", "cpu", "python -m warp_erosion.bench", groups=("solver",))
    text = path.read_text(encoding="utf-8")
    assert "intro kept" in text and "| gpu table |" in text
    assert "| second cpu table |" in text and "| first cpu table |" not in text
    assert text.count("<!-- bench-section: ") == 2 and text.count("<!-- /bench-section -->") == 2
    assert text.index("NVIDIA H100") < text.index("second cpu table")  # earlier sections keep their place


def test_scaled_example_has_the_quoted_size():
    # The large peer case: example_sph at h = 0.3 re-laid at spacing h/2 is 1.19 M particles,
    # inside the halved block, with its mass and dt following h (checked on the CPU, not run).
    import numpy as np
    import pytest
    import warp as wp

    from warp_erosion import bench_peer as bench

    try:
        _, _, scaled = bench._example_classes()
    except ImportError:
        pytest.skip("warp.examples.core.example_sph is not importable")
    with wp.ScopedDevice("cpu"), bench._scoped_timers_off():
        example = scaled(stage_path=None)
    assert example.smoothing_length == bench.PEER_SCALED_H
    assert example.n == int(80.0 * 20.0 * 20.0 / bench.PEER_SCALED_H**3)
    assert 1.1e6 < example.n < 1.3e6
    assert example.particle_mass == pytest.approx(0.01 * bench.PEER_SCALED_H**3)
    x = example.x.numpy()
    assert np.all(x.max(axis=0) <= np.array([10.0, 40.0, 10.0]) + 0.5 * bench.PEER_SCALED_H)
