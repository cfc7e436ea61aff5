"""The command line under hostile or careless use: every bad output path, override or re-run ends
in one line and exit 2 (before anything is sampled), an earlier run's files are never mixed with
a new run's, and what the run prints and writes is what it says."""

from __future__ import annotations

import json
import os
import re
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

TINY = """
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
"""

# Fluid thrown at 60 m/s, three times the sound speed, into a volume-sampled slab.
TUNNEL = """
name = "tunnel"
[simulation]
fps = 50
max_speed = 1000.0
[domain]
upper = [0.6, 0.4, 0.4]
[fluid]
spacing = 0.02
sound_speed = 20.0
[[fluid.block]]
lower = [0.02, 0.1, 0.1]
upper = [0.22, 0.3, 0.3]
velocity = [60.0, 0.0, 0.0]
[[solid]]
name = "slab"
mesh = "box"
scale = [0.12, 0.4, 0.4]
translation = [0.45, 0.2, 0.2]
"""

# Run main() for several command lines in one child process: Warp starts once, not per case.
# "no-sampling" replaces Scene so that a run that gets as far as sampling fails loudly.
_CHILD = r"""
import contextlib, io, json, sys
import warp_erosion.run as run
if sys.argv[1] == "no-sampling":
    import warp_erosion.scene as scene

    def _refuse(*args, **kwargs):
        raise AssertionError("the scene was sampled")

    scene.Scene = _refuse
results = []
for argv in json.loads(sys.argv[2]):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = run.main(argv)
        except SystemExit as exc:
            rc = exc.code
        except Exception as exc:
            rc, err = "crash", io.StringIO(repr(exc))
    results.append({"rc": rc, "out": out.getvalue(), "err": err.getvalue()})
print(json.dumps(results))
"""


def _main(*argvs: list[str], mode: str = "run", cwd=None) -> list[dict]:
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, mode, json.dumps([list(a) for a in argvs])],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.splitlines()[-1])


def _error_line(result: dict) -> str:
    """The one line of a refused run (Warp's own start-up lines aside)."""
    lines = [line for line in result["err"].splitlines() if line.strip()]
    assert result["rc"] == 2 and len(lines) == 1 and lines[0].startswith("error: "), result
    return lines[0]


@pytest.fixture(scope="module")
def scenes(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("scenes")
    (folder / "tiny.toml").write_text(TINY)
    (folder / "tunnel.toml").write_text(TUNNEL)
    return folder


def _args(scenes: Path, out: Path | str, *more: str, scene: str = "tiny.toml") -> list[str]:
    return [str(scenes / scene), "--device", "cpu", "--quiet", "--output", str(out), *more]


# ------------------------------------------------------------------------------------------
# Output paths: one line naming the path and the reason, exit 2, before anything is sampled
# ------------------------------------------------------------------------------------------


def test_output_paths_that_cannot_be_made_are_one_line_and_exit_2_before_sampling(scenes, tmp_path):
    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder")
    cases = {
        "/proc/x": ("/proc/x", "No such file or directory"),  # under /proc nothing can be made
        str(a_file): (str(a_file), "is a file, not a folder"),  # the output folder is a file
        str(a_file / "below"): (str(a_file), "is a file, not a folder"),  # a file on the way
        str(tmp_path / ("n" * 300)): ("n" * 100, "File name too long"),
    }
    if not Path("/proc").is_dir():
        del cases["/proc/x"]
    writable = tmp_path / "fine"
    *results, control = _main(*(_args(scenes, out) for out in [*cases, writable]), mode="no-sampling")
    for (out, (named, reason)), result in zip(cases.items(), results, strict=True):
        line = _error_line(result)
        assert line.startswith("error: output folder ") and named in line and reason in line, (out, line)
    assert not list(a_file.parent.glob("n*"))
    # The control: a folder that can be written gets as far as sampling (refused in this child);
    # the run failed, so the empty folder it prepared is removed again.
    assert control["rc"] == "crash" and "sampled" in control["err"]
    assert not (writable / "tiny").exists()


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root writes into any folder")
def test_an_unwritable_output_folder_is_one_line_and_exit_2(scenes, tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(stat.S_IRUSR | stat.S_IXUSR)
    try:
        (result,) = _main(_args(scenes, locked), mode="no-sampling")
    finally:
        locked.chmod(stat.S_IRWXU)
    line = _error_line(result)
    assert str(locked) in line and "Permission denied" in line


@pytest.mark.skipif(not Path("/sys/kernel").is_dir(), reason="needs a /sys that refuses new folders")
def test_a_folder_the_os_refuses_even_to_root_is_one_line_and_exit_2(scenes):
    (result,) = _main(_args(scenes, "/sys/kernel/warp_erosion_test"), mode="no-sampling")
    assert "/sys/kernel/warp_erosion_test" in _error_line(result)


# ------------------------------------------------------------------------------------------
# Re-runs: refuse to mix, --overwrite clears exactly the run's files, --resume cleans up
# ------------------------------------------------------------------------------------------

OWNED_SCENE = """
name = "owned"
[simulation]
fps = 50
[domain]
upper = [0.3, 0.3, 0.3]
[fluid]
spacing = 0.03
[[fluid.block]]
lower = [0.0, 0.0, 0.0]
upper = [0.12, 0.15, 0.3]
[[solid]]
name = "rock"
mesh = "box"
scale = [0.06, 0.06, 0.06]
translation = [0.2, 0.03, 0.15]
[output]
usd = "owned.usdc"
usd_layout = "clips"
ply = true
[render]
images = true
width = 32
height = 24
animation = "owned.gif"
"""


def test_a_rerun_is_refused_and_overwrite_clears_only_the_runs_files(tmp_path):
    scene = tmp_path / "owned.toml"
    scene.write_text(OWNED_SCENE)
    out = tmp_path / "out"
    run = out / "owned"
    first, again = _main(
        [str(scene), "--device", "cpu", "--quiet", "--output", str(out), "--frames", "3"],
        [str(scene), "--device", "cpu", "--quiet", "--output", str(out), "--frames", "1"],
    )
    assert first["rc"] == 0, first
    written = sorted(p.relative_to(run).as_posix() for p in run.rglob("*") if p.is_file())
    for name in ("checkpoint.npz", "frames/frame_00003.npz", "renders/frame_00003.png", "owned.gif"):
        assert name in written
    assert "rock.ply" in written and "owned.usdc" in written
    assert "owned_frames/owned.000003.usdc" in written
    line = _error_line(again)
    assert str(run) in line and "--overwrite" in line and "--resume" in line
    after_refusal = sorted(p.relative_to(run).as_posix() for p in run.rglob("*") if p.is_file())
    assert after_refusal == written  # nothing touched

    # Files that are not the run's: beside its own, inside its folders, and a folder of their own.
    unrelated = ["notes.txt", "frames/my_frame.npz", "renders/sketch.png", "mine/frame_00001.npz"]
    unrelated += ["owned_frames/readme.txt", ".hidden.tmp", "other.usdc"]
    for name in unrelated:
        (run / name).parent.mkdir(parents=True, exist_ok=True)
        (run / name).write_text("keep me")
    (result,) = _main(
        [str(scene), "--device", "cpu", "--quiet", "--output", str(out), "--frames", "1", "--overwrite"]
    )
    assert result["rc"] == 0, result
    for name in unrelated:
        assert (run / name).read_text() == "keep me", name
    now = sorted(p.relative_to(run).as_posix() for p in run.rglob("*") if p.is_file())
    ours = sorted(set(now) - set(unrelated))
    assert [n for n in ours if n.startswith("frames/")] == [
        "frames/frame_00000.npz",
        "frames/frame_00001.npz",
    ]
    assert [n for n in ours if n.startswith("renders/")] == [
        "renders/frame_00000.png",
        "renders/frame_00001.png",
    ]
    assert "owned_frames/owned.000002.usdc" not in ours and "owned_frames/owned.000001.usdc" in ours
    with np.load(run / "checkpoint.npz") as data:
        assert int(data["frame"]) == 1


def test_overwrite_removes_an_earlier_runs_folders_once_empty(tmp_path):
    import warp_erosion as we
    from warp_erosion.output import prepare_run_directory, run_files

    config = we.load_scene_config(
        {"name": "x", "fluid": {"block": [{"lower": [0, 0, 0], "upper": [0.1] * 3}]}}
    )
    run = tmp_path / "x"
    (run / "frames").mkdir(parents=True)
    (run / "frames" / "frame_00007.npz").write_bytes(b"old")
    (run / "frames" / ".frame_00008.npz.0123abcd.tmp").write_bytes(b"half")
    (run / "renders").mkdir()
    (run / "renders" / "frame_00007.png").write_bytes(b"old")
    (run / "renders" / "keep.txt").write_text("mine")
    assert [p.name for p in run_files(config, run)] == [
        ".frame_00008.npz.0123abcd.tmp",
        "frame_00007.npz",
        "frame_00007.png",
    ]
    removed = prepare_run_directory(config, run, overwrite=True)
    assert len(removed) == 3 and not (run / "frames").exists()
    assert (run / "renders" / "keep.txt").read_text() == "mine"


def test_resume_removes_only_the_temporaries_of_interrupted_writes(scenes, tmp_path):
    out = tmp_path / "out"
    run = out / "tiny"
    (first,) = _main(_args(scenes, out, "--frames", "2"))
    assert first["rc"] == 0, first
    # What a SIGKILL in the middle of writes leaves: our temporaries and the USD writer's.
    stale = ["frames/.frame_00003.npz.1a2b3c4d.tmp", ".checkpoint.npz.deadbeef.tmp", "tiny.tmp4242.usdc"]
    kept = ["frames/notes.tmp", ".hidden.tmp", "x.tmp4242.txt", "frames/.frame_00003.npz.tmp"]
    for name in stale + kept:
        (run / name).write_text("x")
    (result,) = _main(_args(scenes, out, "--frames", "3", "--resume"))
    assert result["rc"] == 0, result
    for name in stale:
        assert not (run / name).exists(), name
    for name in kept:
        assert (run / name).exists(), name
    assert (run / "frames" / "frame_00003.npz").is_file()


# ------------------------------------------------------------------------------------------
# --set and --images
# ------------------------------------------------------------------------------------------


def test_set_overrides_scene_keys_and_images_turns_on_renders(scenes, tmp_path):
    out = tmp_path / "out"
    (result,) = _main(
        _args(
            scenes,
            out,
            "--frames",
            "1",
            "--set",
            "simulation.fps=25",
            "--set",
            "fluid.block.0.upper=[0.1, 0.06, 0.1]",
            "--set",
            "render.width=40",
            "--set",
            "render.height=30",
            "--images",
        )
    )
    assert result["rc"] == 0, result
    assert "t = 0.04 s" in result["out"]  # 1 frame at 25 fps
    assert "75 (75 fluid" in result["out"]  # 5 × 3 × 5 particles: the block was cut down
    from PIL import Image

    with Image.open(out / "tiny" / "renders" / "frame_00001.png") as image:
        assert image.size == (40, 30)


@pytest.mark.parametrize(
    "override, named",
    [
        ("fluid.spacingg=0.02", "spacingg"),  # an unknown key, as the loader names it
        ("fluid.spacing=-0.02", "[fluid].spacing"),  # a value out of range
        ("fluid.spacing=fast", "[fluid].spacing"),  # a word for a number
        ("fluid.block.3.velocity=[1, 0, 0]", "index 3"),  # no such block
        ("fluid.spacing.x=1", "fluid.spacing is a number"),  # a key below a value
        ("fluid.spacing", "expected key=value"),  # no value
    ],
)
def test_a_bad_override_is_one_line_naming_it(override, named):
    from warp_erosion.config import SceneError, load_scene_config
    from warp_erosion.overrides import apply_overrides

    config = load_scene_config(
        {"name": "tiny", "fluid": {"block": [{"lower": [0, 0, 0], "upper": [0.1, 0.1, 0.1]}]}}
    )
    with pytest.raises(SceneError) as info:
        apply_overrides(config, ["simulation.fps=25", override])
    message = str(info.value)
    assert "\n" not in message and message.startswith(f"--set {override}") and named in message


def test_overrides_are_toml_values_validated_like_the_file():
    from warp_erosion.config import load_scene_config
    from warp_erosion.overrides import apply_overrides, parse_override

    assert parse_override("render.color_by=speed").value == "speed"  # a bare word: a string
    assert parse_override('name="a=b"').value == "a=b"
    assert parse_override("solid.0.erosion_rate=2").path == ("solid", 0, "erosion_rate")
    assert parse_override("x=1\ny = 2").value == "1\ny = 2"  # one key only
    base = load_scene_config(
        {
            "fluid": {"block": [{"lower": [0, 0, 0], "upper": [0.1, 0.1, 0.1]}]},
            "solid": [{"mesh": "box", "scale": 0.05, "translation": [0.5, 0.5, 0.5]}],
        }
    )
    config = apply_overrides(
        base,
        [
            "fluid.spacing=0.01",
            "solid.0.erosion_rate=2",
            "render.images=true",
            "fluid.block.0.velocity=[1,0,0]",
        ],
    )
    assert config.fluid.spacing == 0.01 and config.solid[0].erosion_rate == 2.0
    assert config.render.images is True and tuple(config.fluid.block[0].velocity) == (1.0, 0.0, 0.0)
    assert base.fluid.spacing == 0.02  # the original is left as it was
    assert apply_overrides(base, []) is base


def test_a_bad_set_on_the_command_line_is_one_line_and_exit_2(scenes, tmp_path):
    (result,) = _main(_args(scenes, tmp_path, "--set", "fluid.viscosityy=1"), mode="no-sampling")
    line = _error_line(result)
    assert "--set fluid.viscosityy=1" in line and "viscosity" in line
    assert not list(tmp_path.iterdir())  # refused before the folder was made


# ------------------------------------------------------------------------------------------
# Resume with nothing left to run
# ------------------------------------------------------------------------------------------


def test_resume_with_fewer_frames_than_done_says_nothing_is_left_and_touches_nothing(scenes, tmp_path):
    first, second = _main(
        _args(scenes, tmp_path, "--frames", "6"), _args(scenes, tmp_path, "--frames", "5", "--resume")
    )
    assert first["rc"] == 0, first
    assert second["rc"] == 0, second
    assert "nothing left to run" in second["out"] and "of 5" not in second["out"]
    assert "frames up to 6" in second["out"]
    with np.load(tmp_path / "tiny" / "checkpoint.npz") as data:
        assert int(data["frame"]) == 6
    assert len(list((tmp_path / "tiny" / "frames").glob("frame_*.npz"))) == 7


# ------------------------------------------------------------------------------------------
# Fluid inside solids, in the log and the summary
# ------------------------------------------------------------------------------------------


def test_fluid_tunnelling_into_a_solid_is_logged_each_frame_and_summarised(scenes, tmp_path):
    args = [str(scenes / "tunnel.toml"), "--device", "cpu", "--output", str(tmp_path), "--frames", "1"]
    (result,) = _main(args)
    assert result["rc"] == 0, result
    logged = re.search(r"INFO: frame 1: (\d+) fluid particles inside solids", result["err"])
    assert logged and int(logged.group(1)) > 50, result["err"]
    assert f"in solids   {logged.group(1)} fluid particles at the last frame" in result["out"]


# ------------------------------------------------------------------------------------------
# Quiet start, file modes, the file count, the program name
# ------------------------------------------------------------------------------------------


def _cli(*args, **kw):
    return subprocess.run(
        [sys.executable, "-m", "warp_erosion.run", *args], capture_output=True, text=True, timeout=300, **kw
    )


def test_warp_start_up_lines_only_with_verbose_and_no_cuda_driver_warning_on_the_cpu(scenes, tmp_path):
    quiet = _cli(*_args(scenes, tmp_path / "a", "--frames", "1"))
    assert quiet.returncode == 0, quiet.stderr
    assert "CUDA" not in quiet.stderr and "Warp " not in quiet.stderr and "Module " not in quiet.stderr
    loud = _cli(*_args(scenes, tmp_path / "b", "--frames", "1", "--verbose"))
    assert loud.returncode == 0, loud.stderr
    assert re.search(r"Warp \S+ initialized", loud.stdout + loud.stderr)


def test_written_files_honour_the_umask(scenes, tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "warp_erosion.run", *_args(scenes, tmp_path, "--frames", "1", "--images")],
        capture_output=True,
        text=True,
        timeout=300,
        preexec_fn=lambda: os.umask(0o027),
    )
    assert proc.returncode == 0, proc.stderr
    run = tmp_path / "tiny"
    for path in (
        run / "checkpoint.npz",
        run / "frames" / "frame_00001.npz",
        run / "renders" / "frame_00001.png",
    ):
        assert stat.S_IMODE(path.stat().st_mode) == 0o640, path


def test_the_summary_counts_every_file_on_disk(tmp_path):
    scene = tmp_path / "owned.toml"
    scene.write_text(OWNED_SCENE)
    (result,) = _main([str(scene), "--device", "cpu", "--quiet", "--output", str(tmp_path), "--frames", "2"])
    assert result["rc"] == 0, result
    on_disk = [p for p in (tmp_path / "owned").rglob("*") if p.is_file()]
    # 3 frames and 3 renders, the GIF, the checkpoint, the PLY, the USD root, its manifest, its
    # mesh layer and 3 frame layers
    assert len(on_disk) == 15
    assert f"output      {len(on_disk)} files in" in result["out"]


def test_help_names_the_program_as_it_was_run():
    script = Path(sys.executable).with_name("warp-erosion")
    if script.is_file():
        proc = subprocess.run([str(script), "--help"], capture_output=True, text=True, timeout=120)
    else:  # not installed as a console script here: run main() under that argv[0]
        code = "import sys; sys.argv[0] = '/usr/bin/warp-erosion'; from warp_erosion.run import main; main()"
        proc = subprocess.run(
            [sys.executable, "-c", code, "--help"], capture_output=True, text=True, timeout=120
        )
    assert proc.returncode == 0 and proc.stdout.startswith("usage: warp-erosion"), proc.stdout
    module = _cli("--help")
    assert module.stdout.startswith("usage: python -m warp_erosion.run"), module.stdout


# ------------------------------------------------------------------------------------------
# Writers: no non-finite value in any field ever reaches a file
# ------------------------------------------------------------------------------------------

ROCK = {
    "name": "rock",
    "simulation": {"fps": 50},
    "domain": {"upper": [0.3, 0.3, 0.3]},
    "fluid": {"spacing": 0.03, "block": [{"lower": [0, 0, 0], "upper": [0.12, 0.15, 0.3]}]},
    "solid": [{"name": "rock", "mesh": "box", "scale": 0.06, "translation": [0.2, 0.03, 0.15]}],
}


@pytest.fixture(scope="module")
def rock_sim():
    import warp_erosion as we

    return we.Simulation(we.load_scene(ROCK, device="cpu"), device="cpu")


def _poison(sim, field: str, particle: int, value: float = np.nan) -> None:
    array = getattr(sim.state, field)
    host = array.numpy().copy()
    host[particle] = value
    array.assign(host)


@pytest.mark.parametrize(
    "field",
    ["positions", "velocities", "density", "pressure", "mass", "normals", "remaining", "shear_stress"],
)
def test_the_frame_and_checkpoint_writers_refuse_a_non_finite_value_in_any_field(rock_sim, tmp_path, field):
    from warp_erosion.output import CheckpointWriter, NpzFrameWriter
    from warp_erosion.solver import SimulationBlowUp

    sim = rock_sim
    phase = sim.state.phase.numpy()
    particle = int(np.argmax(phase == 1))  # a solid sample: the stability check never looks at it
    before = getattr(sim.state, field).numpy().copy()
    _poison(sim, field, particle, -np.inf)
    try:
        for writer in (NpzFrameWriter(tmp_path / "frames"), CheckpointWriter(tmp_path / "checkpoint.npz")):
            with pytest.raises(SimulationBlowUp, match=f"non-finite {field} at 1 particles") as info:
                writer.write(sim)
            assert info.value.particle == int(sim.state.ids.numpy()[particle])
    finally:
        getattr(sim.state, field).assign(before)
    assert not [p for p in tmp_path.rglob("*") if p.is_file()]  # nothing written, no temporaries


def test_the_ply_writer_refuses_non_finite_samples_and_inactive_slots_are_not_checked(rock_sim, tmp_path):
    from warp_erosion.model import INACTIVE
    from warp_erosion.output import NpzFrameWriter, PlyWriter
    from warp_erosion.solver import SimulationBlowUp

    sim = rock_sim
    phase = sim.state.phase.numpy().copy()
    solid = int(np.argmax(phase == 1))
    positions = sim.state.positions.numpy().copy()
    _poison(sim, "positions", solid)
    try:
        with pytest.raises(SimulationBlowUp, match="non-finite positions"):
            PlyWriter(tmp_path).start(sim)
        # A slot that takes part in nothing may hold anything: it is not refused.
        sim.state.phase.assign(np.where(np.arange(len(phase)) == solid, INACTIVE, phase).astype(np.int32))
        NpzFrameWriter(tmp_path / "frames").write(sim)
    finally:
        sim.state.positions.assign(positions)
        sim.state.phase.assign(phase)
    assert not (tmp_path / "rock.ply").exists() and (tmp_path / "frames" / "frame_00000.npz").is_file()


def test_npz_frames_can_be_compressed_with_the_same_arrays(rock_sim, tmp_path):
    from warp_erosion.output import NpzFrameWriter

    plain = NpzFrameWriter(tmp_path / "plain").write(rock_sim)
    packed = NpzFrameWriter(tmp_path / "packed", compress=True).write(rock_sim)
    assert packed.stat().st_size < 0.8 * plain.stat().st_size
    with np.load(plain) as a, np.load(packed) as b:
        assert a.files == b.files
        for key in a.files:
            np.testing.assert_array_equal(a[key], b[key])
