"""The command line runs scenes end to end and writes complete frames."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def _run(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "warp_erosion.run", *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd,
    )


def test_default_scene_runs_and_writes_frames(tmp_path):
    proc = _run("--frames", "2", "--output", str(tmp_path), "--device", "cpu", "--quiet")
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    for word in ("particles", "steps", "wall time", "device", "output"):
        assert word in out
    frames = sorted(tmp_path.glob("*/frames/frame_*.npz"))
    # Frame 0 is the initial state.
    assert [f.name for f in frames] == ["frame_00000.npz", "frame_00001.npz", "frame_00002.npz"]
    data = np.load(frames[-1])
    assert data["positions"].shape[1] == 3 and np.all(np.isfinite(data["positions"]))
    assert int(data["frame"]) == 2
    # The default scene erodes the bunny and writes a USD cache with fluid and solid points.
    from warp_erosion.output import read_usd_frames

    usd = read_usd_frames(next(tmp_path.glob("*/*.usdc")))
    assert sorted(usd) == [0, 1, 2]
    assert set(usd[2]) >= {"fluid", "solid"}
    np.testing.assert_array_equal(usd[2]["fluid"]["ids"], data["ids"][data["phase"] == 0])


def test_plan_prints_passes_without_running(tmp_path):
    proc = _run(
        "scenes/dam_break.toml",
        "--plan",
        "--device",
        "cpu",
        cwd=str(ROOT),
    )
    assert proc.returncode == 0, proc.stderr
    assert "[skip] surface_tension" in proc.stdout
    assert "[run ] density_pressure" in proc.stdout
    # Every pass of every stage the pipeline reports, the per-frame ones (reorder, detach)
    # included, stages in the order they first appear.
    import warp_erosion as we

    plan = we.Simulation(we.load_scene(str(ROOT / "scenes/dam_break.toml"), device="cpu"), "cpu").plan()
    lines = proc.stdout.splitlines()
    stages = [line[:-1] for line in lines if line.endswith(":") and not line.startswith(" ")]
    assert stages == list(dict.fromkeys(p.stage for p in plan)) and len(stages) >= 4
    assert "reorder" in {p.name for p in plan}
    assert sum(line.startswith(("  [run ]", "  [skip]")) for line in lines) == len(plan)
    assert not list(tmp_path.iterdir())


def test_render_output_writes_pngs_and_no_images_compiles_no_splat_kernel(tmp_path):
    scene = tmp_path / "tiny.toml"
    scene.write_text(
        """
name = "tiny"
[simulation]
fps = 50
[domain]
upper = [0.2, 0.2, 0.2]
[fluid]
spacing = 0.02
[[fluid.block]]
lower = [0.0, 0.0, 0.0]
upper = [0.1, 0.1, 0.1]
[render]
images = true
width = 64
height = 48
animation = "tiny.gif"
"""
    )
    proc = _run(str(scene), "--frames", "2", "--output", str(tmp_path), "--device", "cpu", "--quiet")
    assert proc.returncode == 0, proc.stderr
    pngs = sorted(tmp_path.glob("tiny/renders/frame_*.png"))
    assert len(pngs) == 3  # frames 0, 1, 2
    from PIL import Image

    with Image.open(pngs[-1]) as im:
        assert im.size == (64, 48)
        assert len(np.unique(np.asarray(im).reshape(-1, 3), axis=0)) > 4  # not a blank background
    assert (tmp_path / "tiny" / "tiny.gif").is_file()
    # Without [render] images nothing builds the splat module, although it is imported.
    code = f"""
import warp as wp, warp_erosion as we
sim = we.Simulation(we.load_scene({str(scene)!r}.replace('tiny.toml', 'tiny.toml')), 'cpu')
sim.run(frames=1)
m = wp.get_module('warp_erosion.kernels.splat')
print('splat execs', len(m.execs))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert "splat execs 0" in out.stdout, out.stderr


def test_ply_export_of_the_solid_samples(tmp_path):
    scene = tmp_path / "ply.toml"
    scene.write_text(
        """
name = "ply"
[simulation]
fps = 50
[domain]
upper = [0.3, 0.3, 0.3]
[fluid]
spacing = 0.02
[[fluid.block]]
lower = [0.0, 0.2, 0.0]
upper = [0.3, 0.28, 0.3]
[[solid]]
name = "ball"
mesh = "sphere"
scale = 0.08
translation = [0.15, 0.1, 0.15]
[output]
ply = true
"""
    )
    proc = _run(str(scene), "--frames", "1", "--output", str(tmp_path), "--device", "cpu", "--quiet")
    assert proc.returncode == 0, proc.stderr
    import trimesh

    cloud = trimesh.load(tmp_path / "ply" / "ball.ply")
    points = np.asarray(cloud.vertices)
    assert len(points) > 100
    assert np.linalg.norm(points - [0.15, 0.1, 0.15], axis=1).max() <= 0.08 + 1e-6


API_SCENE = """
name = "api"
[simulation]
fps = 50
[domain]
upper = [0.3, 0.3, 0.3]
[fluid]
spacing = 0.02
[[fluid.block]]
lower = [0.0, 0.0, 0.0]
upper = [0.1, 0.2, 0.3]
[[solid]]
name = "rock"
mesh = "box"
scale = [0.06, 0.06, 0.06]
translation = [0.2, 0.03, 0.15]
erosion_rate = 50.0
critical_stress = 0.05
[output]
usd = "api.usdc"
ply = true
"""


def _files(root):
    return sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())


def test_a_notebook_run_with_writers_for_writes_what_the_cli_writes(tmp_path):
    import warp_erosion as we
    from warp_erosion.output import read_usd_frames

    scene_file = tmp_path / "api.toml"
    scene_file.write_text(API_SCENE)
    cli, api = tmp_path / "cli", tmp_path / "api"
    proc = _run(str(scene_file), "--frames", "2", "--output", str(cli), "--device", "cpu", "--quiet")
    assert proc.returncode == 0, proc.stderr

    sim = we.Simulation(we.load_scene(str(scene_file), device="cpu"), device="cpu")
    writers = we.output.writers_for(sim, api / "api")
    # In the order of the registry, the checkpoint last; no renderer for a scene without images.
    kinds = [type(w).__name__ for w in writers]
    assert kinds == ["NpzFrameWriter", "UsdFrameWriter", "PlyWriter", "CheckpointWriter"]
    assert all(isinstance(w, we.Writer) for w in writers)
    sim.run(frames=2, writers=writers)

    names = _files(cli)
    assert names == _files(api)
    assert "api/frames/frame_00002.npz" in names and "api/rock.ply" in names
    for name in names:
        a, b = cli / name, api / name
        if name.endswith(".npz"):
            with np.load(a) as x, np.load(b) as y:
                assert x.files == y.files, name
                for key in x.files:
                    np.testing.assert_array_equal(x[key], y[key], err_msg=f"{name}: {key}")
        elif name.endswith(".ply"):
            assert a.read_bytes() == b.read_bytes(), name
    ua, ub = read_usd_frames(cli / "api" / "api.usdc"), read_usd_frames(api / "api" / "api.usdc")
    assert sorted(ua) == sorted(ub) == [0, 1, 2]
    for frame in ua:
        for group in ua[frame]:
            for key, value in ua[frame][group].items():
                np.testing.assert_array_equal(value, ub[frame][group][key], err_msg=f"{frame} {group} {key}")


def test_a_usd_path_without_a_usd_extension_is_one_line_and_exit_2(tmp_path):
    scene = tmp_path / "bad.toml"
    scene.write_text(API_SCENE.replace('usd = "api.usdc"', 'usd = "api.txt"'))
    proc = _run(str(scene), "--frames", "1", "--output", str(tmp_path), "--device", "cpu", "--quiet")
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line and not line.startswith("Warp CUDA warning")]
    assert len(lines) == 1 and lines[0].startswith("error: [output].usd:"), proc.stderr
    assert "api.txt" in lines[0] and ".usdc" in lines[0]
