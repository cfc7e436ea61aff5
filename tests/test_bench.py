"""The benchmark harness prints one well-formed table and keeps one Markdown section per device;
its package imports as a DAG, each module on its own, with no module using another's private names.

No timing is asserted (the project forbids it): only the shape of the rows and what they say.
"""

from __future__ import annotations

import ast
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
BENCH = ROOT / "warp_erosion" / "bench"
MODULES = sorted(p.stem for p in BENCH.glob("*.py") if p.stem != "__main__")
COLUMNS = ["group", "case", "particles", "ms", "per", "rate [1/s]", "ratio", "memory/particle", "notes"]
OPTIONAL = {"sampling": "trimesh", "usd": "pxr"}  # bench modules that need an optional dependency


def _table_rows(text: str) -> tuple[list[str], list[list[str]]]:
    lines = [line for line in text.splitlines() if line.startswith("| ")]
    cells = [[c.strip() for c in line.strip().strip("|").split("|")] for line in lines]
    return cells[0], cells[1:]


def _bench(*args: str, timeout: int = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "warp_erosion.bench", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
    )


def test_quick_solver_rows_are_well_formed(tmp_path):
    out = tmp_path / "performance.md"
    proc = _bench("--device", "cpu", "--quick", "--only", "solver", "--markdown", str(out))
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
    assert "What differs between `example_sph`" not in text  # the peer notes only under peer rows


def test_a_device_that_is_not_there_is_one_line_and_exit_2():
    proc = _bench("--device", "cuda:99", timeout=60)
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    assert len(lines) == 1 and "cuda:99" in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr and "| group " not in proc.stdout


def test_markdown_replaces_only_the_same_devices_section(tmp_path):
    from warp_erosion.bench.table import write_markdown

    path = tmp_path / "performance.md"
    path.write_text(
        "# Performance\n\nintro kept\n\n<!-- bench-section: NVIDIA H100 -->\n## NVIDIA H100\n\n"
        "| gpu table |\n<!-- /bench-section -->\n",
        encoding="utf-8",
    )
    write_markdown(path, "| first cpu table |", "cpu", "python -m warp_erosion.bench")
    write_markdown(path, "| second cpu table |", "cpu", "python -m warp_erosion.bench", "notes\n\n- one")
    text = path.read_text(encoding="utf-8")
    assert "intro kept" in text and "| gpu table |" in text
    assert "| second cpu table |" in text and "| first cpu table |" not in text
    assert text.count("<!-- bench-section: ") == 2 and text.count("<!-- /bench-section -->") == 2
    assert text.index("NVIDIA H100") < text.index("second cpu table")  # earlier sections keep their place
    assert "| second cpu table |\n\nnotes\n\n- one\n\n<!-- /bench-section -->" in text


def test_peer_differences_are_a_markdown_list():
    from warp_erosion.bench.peer import PEER_DIFFERENCES, differences_markdown

    lines = differences_markdown().splitlines()
    assert lines[0].startswith("What differs between `example_sph`") and lines[1] == ""
    assert lines[2:] == [f"- {text}" for text in PEER_DIFFERENCES]


def test_mean_neighbours_equals_a_brute_force_count():
    import warp as wp

    from warp_erosion.bench.timing import mean_neighbours

    rng = np.random.default_rng(3)
    points = rng.random((400, 3)).astype(np.float32)
    radius = 0.15
    d2 = ((points[:, None, :] - points[None, :, :]) ** 2).sum(axis=2)
    expected = (d2 < radius * radius).sum(axis=1).mean() - 1.0  # without the point itself
    positions = wp.array(points, dtype=wp.vec3, device="cpu")
    assert mean_neighbours(positions, radius, "cpu") == pytest.approx(expected, abs=1e-9)


def test_array_bytes_counts_each_array_once_through_owned_parts():
    import warp as wp

    from warp_erosion.bench.timing import array_bytes

    class Foreign:  # not a warp_erosion class: its attributes are not entered unless it is an owner
        def __init__(self):
            self.hidden = wp.zeros(1000, dtype=wp.float32, device="cpu")

    class Owner:
        def __init__(self):
            self.a = wp.zeros(10, dtype=wp.float32, device="cpu")  # 40 B
            self.same = self.a  # counted once
            self.parts = [
                wp.zeros(4, dtype=wp.vec3, device="cpu"),
                {"k": wp.zeros(2, dtype=wp.int32, device="cpu")},
            ]
            self.foreign = Foreign()

    owner = Owner()
    assert array_bytes([owner]) == 40 + 48 + 8
    assert array_bytes([owner, owner.foreign]) == array_bytes([owner.foreign, owner]) == 40 + 48 + 8 + 4000


def test_array_bytes_counts_views_of_one_buffer_once():
    # The neighbour grid's keys, ranks and arrivals are int32 views of one byte buffer, and the
    # frame reorder's typed views start where it does: the union of byte ranges, not their sum.
    import warp as wp

    from warp_erosion.bench.timing import array_bytes

    class Views:
        def __init__(self):
            self.buffer = wp.zeros(120, dtype=wp.uint8, device="cpu")
            base = self.buffer.ptr
            self.thirds = [
                wp.array(ptr=base + 40 * k, dtype=wp.int32, shape=10, device="cpu") for k in range(3)
            ]
            self.typed = wp.array(ptr=base, dtype=wp.vec3, shape=10, device="cpu")  # all 120 B
            self.slice = self.thirds[1][2:7]  # inside the second third
            self.apart = wp.zeros(5, dtype=wp.float32, device="cpu")

    views = Views()
    assert array_bytes([views]) == 120 + 20
    del views.buffer, views.typed
    views.thirds.pop(1)  # a gap: [0, 40) and [80, 120), the slice's [48, 68)
    assert array_bytes([views]) == 40 + 20 + 40 + 20


def test_usd_rows_measure_every_frame_layer(tmp_path):
    pytest.importorskip("pxr")
    from warp_erosion.bench.usd import bench_usd

    rows = bench_usd(sizes=(200,), frames=2, tmpdir=str(tmp_path), all_fields=False)
    assert [r["name"] for r in rows] == ["usdc", "usda"]
    for row in rows:
        assert row["points"] == 200 and row["ms_per_frame"] > 0
        assert row["bytes_per_frame"] > 12 * 200  # at least the positions of every point


def test_scaled_example_has_the_quoted_size():
    # The large peer case: example_sph at h = 0.3 re-laid at spacing h/2 is 1.19 M particles,
    # inside the halved block, with its mass and dt following h (checked on the CPU, not run).
    import warp as wp

    from warp_erosion.bench import peer
    from warp_erosion.bench.timing import scoped_timers_off

    try:
        _, _, scaled = peer.example_classes()
    except ImportError:
        pytest.skip("warp.examples.core.example_sph is not importable")
    with wp.ScopedDevice("cpu"), scoped_timers_off():
        example = scaled(stage_path=None)
    assert example.smoothing_length == peer.PEER_SCALED_H
    assert example.n == int(80.0 * 20.0 * 20.0 / peer.PEER_SCALED_H**3)
    assert 1.1e6 < example.n < 1.3e6
    assert example.particle_mass == pytest.approx(0.01 * peer.PEER_SCALED_H**3)
    x = example.x.numpy()
    assert np.all(x.max(axis=0) <= np.array([10.0, 40.0, 10.0]) + 0.5 * peer.PEER_SCALED_H)


# ------------------------------------------------------------------------------------------------
# The package's shape
# ------------------------------------------------------------------------------------------------


def _bench_imports(module: str) -> list[tuple[str, list[str]]]:
    """(imported bench module, names taken from it) for each import of another bench module in
    ``module``; a ``from . import x`` counts as importing ``x``."""
    tree = ast.parse((BENCH / f"{module}.py").read_text(encoding="utf-8"))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level == 1 or (node.module or "").startswith("warp_erosion.bench"):
                target = (node.module or "").removeprefix("warp_erosion.bench").strip(".")
                if target:
                    found.append((target.split(".")[0], [a.name for a in node.names]))
                else:
                    found += [(a.name, []) for a in node.names]
        elif isinstance(node, ast.Import):
            found += [
                (a.name.split(".")[2], []) for a in node.names if a.name.startswith("warp_erosion.bench.")
            ]
    return found


def test_the_bench_modules_are_the_expected_ones():
    assert "__init__" in MODULES and {"cli", "suite", "table", "timing", "solver", "peer"} <= set(MODULES)


def test_no_bench_module_imports_another_modules_private_names():
    offences = []
    for module in MODULES:
        private_modules = set()
        for target, names in _bench_imports(module):
            offences += [f"{module} imports {target}.{n}" for n in names if n.startswith("_")]
            if not names:
                private_modules.add(target)
        # ... nor reaches a private name through a module it imported (``peer._helper``).
        tree = ast.parse((BENCH / f"{module}.py").read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if (
                isinstance(node, ast.Attribute)
                and isinstance(node.value, ast.Name)
                and node.value.id in private_modules
                and node.attr.startswith("_")
            ):
                offences.append(f"{module} uses {node.value.id}.{node.attr}")
    assert offences == []


def test_the_bench_modules_import_each_other_as_a_dag():
    graph = {m: {t for t, _ in _bench_imports(m)} for m in MODULES}
    assert all(t in graph for targets in graph.values() for t in targets), graph
    done: set[str] = set()
    while len(done) < len(graph):
        ready = {m for m, targets in graph.items() if m not in done and targets <= done}
        assert ready, f"import cycle among {sorted(set(graph) - done)}: {graph}"
        done |= ready
    assert graph["table"] == set()  # the bottom: every other module may import it


@pytest.mark.parametrize("module", MODULES)
def test_each_bench_module_imports_alone_in_a_fresh_interpreter(module):
    name = "warp_erosion.bench" + ("" if module == "__init__" else f".{module}")
    proc = subprocess.run(
        [sys.executable, "-c", f"import {name}"], capture_output=True, text=True, timeout=120, cwd=ROOT
    )
    if proc.returncode and f"No module named '{OPTIONAL.get(module)}'" in proc.stderr:
        pytest.skip(f"{name} needs {OPTIONAL[module]}")
    assert proc.returncode == 0, proc.stderr


def test_pass_rows_of_the_developed_flow_name_the_time_and_cover_a_step():
    from warp_erosion.bench.solver import bench_passes

    lattice = bench_passes("cpu", 500, steps=1)
    developed = bench_passes("cpu", 500, steps=1, settle=0.05)
    names = {r.case for r in lattice}  # each list runs slowest first: compare as sets
    assert {r.case for r in developed} == {name + ", after 0.05 s of flow" for name in names}
    assert {"density_pressure", "fluid_forces", "neighbour_grid"} <= names
    for row in lattice + developed:
        assert row.group == "passes" and row.ms >= 0 and row.particles == lattice[0].particles
