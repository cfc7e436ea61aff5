"""The command line runs scenes end to end and writes complete frames."""

from __future__ import annotations

import os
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
    from warp_erosion.output import read_usd_frames, solid_groups

    usd = read_usd_frames(next(tmp_path.glob("*/*.usdc")))
    assert sorted(usd) == [0, 1, 2]
    assert "fluid" in usd[2] and list(solid_groups(usd[2])) == ["bunny"]  # one prim per object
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


def test_plan_names_the_run_time_conditions_of_a_pass():
    proc = _run("bunny_erosion", "--plan", "--device", "cpu", cwd=str(ROOT))
    assert proc.returncode == 0, proc.stderr
    frame_end = proc.stdout.split("frame end:")[1].split("check:")[0]
    density = next(line for line in frame_end.splitlines() if "density_pressure" in line)
    assert density.endswith("[only in a frame where samples detached]")
    erosion = next(line for line in proc.stdout.splitlines() if " erosion " in line)
    assert erosion.endswith("[only when erosion is due]")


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
    assert len(lines) == 1 and lines[0].startswith("error: [output].usd"), proc.stderr
    assert "api.txt" in lines[0] and ".usdc" in lines[0]
    assert not (tmp_path / "api").exists()  # refused before the run's folder was made


def test_output_compress_writes_deflated_npz_frames(tmp_path):
    import zipfile

    import warp_erosion as we

    data = {
        "name": "packed",
        "domain": {"upper": [0.2, 0.2, 0.2]},
        "fluid": {"spacing": 0.02, "block": [{"lower": [0, 0, 0], "upper": [0.1, 0.1, 0.1]}]},
        "output": {"usd": "", "compress": True},
    }
    sim = we.Simulation(we.load_scene(data, device="cpu"), device="cpu")
    sim.run(frames=1, writers=we.writers_for(sim, tmp_path / "packed"))
    frame = tmp_path / "packed" / "frames" / "frame_00001.npz"
    with zipfile.ZipFile(frame) as z:
        assert {i.compress_type for i in z.infolist()} == {zipfile.ZIP_DEFLATED}
    with np.load(frame) as d:
        np.testing.assert_array_equal(d["positions"], sim.state.positions.numpy())


def test_the_default_scene_renders_its_frames_and_a_contact_sheet(tmp_path):
    import warp_erosion as we
    from warp_erosion.output.images import rendered_frames

    render = we.load_scene_config("bunny_erosion").render
    frames = we.load_scene_config("bunny_erosion").simulation.frames
    # As it ships: a few frames at a modest size, and one picture of them all.
    assert render.images and render.contact_sheet == "sheet.png"
    assert len(rendered_frames(render.every, 0, frames)) == 4 and (render.width, render.height) == (640, 360)
    # Two frames, every other one drawn: frames 0 and 2, side by side on the sheet.
    proc = _run(
        "--frames", "2", "--set", "render.every=2", "--output", str(tmp_path), "--device", "cpu", "--quiet"
    )
    assert proc.returncode == 0, proc.stderr
    renders = tmp_path / "bunny_erosion" / "renders"
    assert sorted(p.name for p in renders.glob("frame_*.png")) == ["frame_00000.png", "frame_00002.png"]
    from PIL import Image

    with Image.open(renders / "frame_00002.png") as im:
        assert im.size == (640, 360)
        assert len(np.unique(np.asarray(im).reshape(-1, 3), axis=0)) > 16  # a picture, not a background
    with Image.open(renders / "sheet.png") as im:
        assert im.size == (2 * 640, 360)
    assert "renders/: frames 0, 2 rendered; contact sheet renders/sheet.png" in proc.stdout


SPILLING_SCENE = """
name = "spill"
[domain]
upper = [0.2, 0.2, 0.2]
[fluid]
spacing = 0.02
[[fluid.block]]
lower = [0.0, 0.0, 0.0]
upper = [0.5, 0.1, 0.1]
"""
"""Valid as a file; refused while sampling (the block pours out of the domain), after the run's
folder was made."""


def test_a_scene_refused_after_its_folder_was_made_leaves_no_empty_folder(tmp_path):
    scene = tmp_path / "spill.toml"
    scene.write_text(SPILLING_SCENE)
    out = tmp_path / "new" / "deeper"
    proc = _run(str(scene), "--output", str(out), "--device", "cpu", "--quiet")
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line]
    assert len(lines) == 1 and "lie outside the domain" in lines[0], proc.stderr
    # The run made new/deeper/spill; all three are gone again, and nothing else was touched.
    assert not (tmp_path / "new").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["spill.toml"]
    # A folder that was there before the run stays, empty or not.
    kept = tmp_path / "kept" / "spill"
    kept.mkdir(parents=True)
    assert _run(str(scene), "--output", str(kept.parent), "--device", "cpu", "--quiet").returncode == 2
    assert kept.is_dir()


def test_the_contact_sheet_is_a_file_the_run_owns(tmp_path):
    from warp_erosion.config import load_scene_config
    from warp_erosion.output.registry import run_files

    config = load_scene_config(
        {
            "name": "owned",
            "fluid": {"block": [{"lower": [0, 0, 0], "upper": [0.1, 0.1, 0.1]}]},
            "render": {"images": True, "contact_sheet": "sheet.png"},
        }
    )
    (tmp_path / "renders").mkdir()
    for name in ("sheet.png", "frame_00000.png", "notes.png"):
        (tmp_path / "renders" / name).write_bytes(b"x")
    owned = {p.name for p in run_files(config, tmp_path)}
    assert {"sheet.png", "frame_00000.png"} <= owned and "notes.png" not in owned


def test_the_api_is_quiet_unless_asked(tmp_path):
    code = (
        "import warp_erosion as we\n"
        "sim = we.Simulation(we.load_scene('drop', device='cpu'), device='cpu')\n"
        "sim.step()\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "WARP_EROSION_VERBOSE"}
    quiet = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=tmp_path)
    assert quiet.returncode == 0, quiet.stderr
    assert "initialized" not in quiet.stdout + quiet.stderr and "Module " not in quiet.stdout + quiet.stderr
    loud = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env={**env, "WARP_EROSION_VERBOSE": "1"}, cwd=tmp_path
    )
    assert "initialized" in loud.stdout + loud.stderr
