"""Interrupted runs keep their finished frames, and --resume continues them exactly."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

SCENE = """
name = "resumable"
[simulation]
fps = 40
[domain]
upper = [0.3, 0.3, 0.2]
[fluid]
spacing = 0.02
xsph = 0.1
[[fluid.block]]
lower = [0.0, 0.0, 0.0]
upper = [0.12, 0.2, 0.2]
[[solid]]
mesh = "box"
scale = [0.06, 0.06, 0.06]
translation = [0.22, 0.03, 0.1]
erosion_rate = 50.0
critical_stress = 0.05
[output]
usd = "resumable.usdc"
"""


def _command(scene: Path, out: Path, *args: str) -> list[str]:
    run = [sys.executable, "-m", "warp_erosion.run", str(scene)]
    return [*run, "--device", "cpu", "--output", str(out), "--quiet", *args]


def _run(scene: Path, out: Path, *args: str, **kw):
    return subprocess.run(_command(scene, out, *args), capture_output=True, text=True, timeout=300, **kw)


def _final(out: Path) -> dict:
    last = sorted((out / "resumable" / "frames").glob("frame_*.npz"))[-1]
    with np.load(last) as data:
        return {k: data[k] for k in data.files}


def test_resume_gives_the_same_result_as_an_uninterrupted_run(tmp_path):
    scene = tmp_path / "scene.toml"
    scene.write_text(SCENE)
    whole, split = tmp_path / "whole", tmp_path / "split"
    assert _run(scene, whole, "--frames", "6").returncode == 0
    assert _run(scene, split, "--frames", "3").returncode == 0
    proc = _run(scene, split, "--frames", "6", "--resume")
    assert proc.returncode == 0, proc.stderr
    a, b = _final(whole), _final(split)
    assert int(a["frame"]) == int(b["frame"]) == 6
    for key in ("positions", "velocities", "density", "phase", "ids"):
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    # The USD cache continued too: frames 0..6 once each, equal to the uninterrupted one.
    from warp_erosion.output import read_usd_frames

    ua = read_usd_frames(whole / "resumable" / "resumable.usdc")
    ub = read_usd_frames(split / "resumable" / "resumable.usdc")
    assert sorted(ub) == list(range(7))
    np.testing.assert_array_equal(ua[6]["fluid"]["positions"], ub[6]["fluid"]["positions"])


def test_resume_refuses_a_changed_scene_and_a_missing_checkpoint(tmp_path):
    scene = tmp_path / "scene.toml"
    scene.write_text(SCENE)
    proc = _run(scene, tmp_path / "none", "--resume")
    assert proc.returncode == 2 and "no checkpoint" in proc.stderr
    assert _run(scene, tmp_path / "o", "--frames", "1").returncode == 0
    scene.write_text(SCENE.replace("xsph = 0.1", "xsph = 0.2"))
    proc = _run(scene, tmp_path / "o", "--frames", "2", "--resume")
    assert proc.returncode == 2 and "different scene" in proc.stderr


@pytest.mark.parametrize("first, second", [("--strict", None), (None, "--strict")])
def test_strict_is_a_run_option_so_resume_works_with_or_without_it(tmp_path, first, second):
    scene = tmp_path / "scene.toml"
    scene.write_text(SCENE)
    out = tmp_path / "out"
    proc = _run(scene, out, "--frames", "2", *filter(None, [first]))
    assert proc.returncode == 0, proc.stderr
    proc = _run(scene, out, "--frames", "3", "--resume", *filter(None, [second]))
    assert proc.returncode == 0, proc.stderr
    assert int(_final(out)["frame"]) == 3


@pytest.mark.parametrize(
    "content, reason",
    [(b"", "empty"), (b"not a checkpoint at all\n", "not an .npz"), (b"PK\x03\x04\x14\x00", "unreadable")],
)
def test_a_corrupt_checkpoint_is_one_line_and_exit_2(tmp_path, content, reason):
    scene = tmp_path / "scene.toml"
    scene.write_text(SCENE)
    checkpoint = tmp_path / "out" / "resumable" / "checkpoint.npz"
    checkpoint.parent.mkdir(parents=True)
    checkpoint.write_bytes(content)
    proc = _run(scene, tmp_path / "out", "--frames", "2", "--resume")
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line and not line.startswith("Warp CUDA warning")]
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert str(checkpoint) in lines[0] and reason in lines[0]


def test_resume_rejects_bad_checkpoints_with_an_input_error_and_leaves_the_simulation_alone(tmp_path):
    import warp_erosion as we
    from warp_erosion.errors import InputError
    from warp_erosion.output import load_checkpoint, resume

    scene = tmp_path / "scene.toml"
    scene.write_text(SCENE)
    sim = we.Simulation(we.load_scene(str(scene), device="cpu"), device="cpu")
    good = sim.checkpoint()
    before = sim.state.numpy(("positions",))["positions"]
    path = tmp_path / "checkpoint.npz"

    def refused(match: str) -> None:
        with pytest.raises(InputError, match=match) as info:
            resume(sim, tmp_path)
        assert "\n" not in str(info.value) and str(path) in str(info.value)
        assert sim.frame == 0
        np.testing.assert_array_equal(sim.state.numpy(("positions",))["positions"], before)

    refused("no checkpoint")
    np.savez(path, **good)
    whole = path.read_bytes()
    path.write_bytes(whole[: len(whole) // 2])  # a copy cut short
    refused("unreadable checkpoint")
    np.save(tmp_path / "one.npy", good["positions"])
    (tmp_path / "one.npy").replace(path)  # one array, not an archive
    refused("not an .npz")
    np.savez(path, positions=good["positions"])  # someone else's archive
    refused("no 'fingerprint'")
    np.savez(path, **{**good, "ids": np.array([object()] * len(good["ids"]))})  # pickled objects
    refused("unreadable checkpoint")
    np.savez(path, **{k: v for k, v in good.items() if k != "velocities"})
    refused("no 'velocities'")
    np.savez(path, **{**good, "positions": good["positions"][:, :2]})
    refused("'positions' is float32 of shape")
    np.savez(path, **{**good, "frame": np.asarray(3.5)})
    refused("'frame'")

    np.savez(path, **{**good, "frame": np.asarray(0)})  # a good one still restores
    assert load_checkpoint(path)["fingerprint"] == good["fingerprint"]
    assert resume(sim, tmp_path) == path


def _start_long_run(tmp_path, frames_to_wait_for: int):
    """A 400-frame run in a child process, returned once it has written that many frames."""
    scene = tmp_path / "scene.toml"
    scene.write_text(SCENE)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        _command(scene, out, "--frames", "400"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # A CI job started in the background inherits SIGINT ignored.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    frames_dir = out / "resumable" / "frames"
    deadline = time.time() + 120
    while time.time() < deadline and len(list(frames_dir.glob("frame_*.npz"))) < frames_to_wait_for:
        time.sleep(0.2)
    return proc, out, frames_dir


def test_ctrl_c_keeps_finished_frames_readable(tmp_path):
    proc, out, frames_dir = _start_long_run(tmp_path, 3)
    os.kill(proc.pid, signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "interrupted" in stdout
    frames = sorted(frames_dir.glob("frame_*.npz"))
    assert len(frames) >= 3
    for f in frames:  # every file on disk is complete
        with np.load(f) as data:
            assert np.all(np.isfinite(data["positions"]))
    assert not list(frames_dir.glob(".*.tmp"))
    from warp_erosion.output import read_usd_frames

    usd = read_usd_frames(out / "resumable" / "resumable.usdc")
    assert sorted(usd) == list(range(len(frames)))


def test_sigterm_stops_like_ctrl_c(tmp_path):
    proc, out, frames_dir = _start_long_run(tmp_path, 2)
    proc.terminate()
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert (out / "resumable" / "checkpoint.npz").is_file()
