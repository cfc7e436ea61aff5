"""USD particle cache writer and reader: validity, round trip, changing counts, metadata,
interruption, bad input, both layouts (value clips; one flattened file) and resume.

A simulation's cache (one prim per solid object, the erosion state in primvars) is tested in
test_usd_frames.py."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdUtils
from usd_harness import FRAME_SOURCE, assert_frame_equal, make_frame, validation_problems, write_cache

from warp_erosion.config import SceneError, load_scene_config
from warp_erosion.output import UsdCacheWriter, read_usd_frames, split_by_phase

REPO_ROOT = Path(__file__).resolve().parents[1]


def _assert_stage_names_only_existing_frames(path: Path, frame_count: int) -> None:
    """The root's time range and clips cover exactly the frames on disk, and every clip layer opens."""
    stage = Usd.Stage.Open(str(path))
    assert stage.GetEndTimeCode() == frame_count - 1
    clip_paths = Usd.ClipsAPI(stage.GetPrimAtPath("/World")).ComputeClipAssetPaths()
    assert len(clip_paths) == frame_count
    for asset in clip_paths:
        assert Sdf.Layer.OpenAsAnonymous(asset.resolvedPath) is not None, asset


@pytest.mark.parametrize("layout", ["clips", "single"])
def test_written_stage_passes_usd_validation_with_all_fields_meshes_and_empty_groups(tmp_path, layout):
    path = tmp_path / "cache.usdc"
    rng = np.random.default_rng(0)
    with UsdCacheWriter(path, fps=30, up_axis="Z", layout=layout) as writer:
        writer.add_mesh(
            "terrain",
            rng.random((6, 3)),
            np.array([[0, 1, 2], [2, 3, 4], [3, 4, 5]]),
            transform=np.diag([1.0, 1.0, 1.0, 1.0]),
        )
        for frame in range(3):
            n = 4 * frame
            fluid = {
                "positions": rng.random((n, 3)),
                "velocities": rng.random((n, 3)),
                "ids": np.arange(n),
                "widths": 0.01,
                "normals": np.tile([0.0, 0.0, 1.0], (n, 1)),
                "density": np.full(n, 1000.0),
                "pressure": rng.random(n),
                "phase": np.zeros(n, dtype=np.int32),
                "colors": rng.random((n, 3)),
            }
            writer.write_frame(frame, {"fluid": fluid, "solid": {}})  # frame 0: both groups empty
    problems = validation_problems(path)
    if layout == "clips":
        problems += validation_problems(writer._frame_path(1))  # a frame layer is a stage by itself
    assert problems == []
    # What a packager (usdzip, asset localisation) collects: every frame layer, nothing unresolved.
    layers, _, unresolved = UsdUtils.ComputeAllDependencies(str(path))
    names = sorted(Path(layer.realPath).name for layer in layers)
    clips = ["cache.000000.usdc", "cache.000001.usdc", "cache.000002.usdc", "cache.static.usdc"]
    assert names == (clips + ["cache.usdc", "manifest.usda"] if layout == "clips" else ["cache.usdc"])
    assert unresolved == []
    assert sorted(read_usd_frames(path)) == [0, 1, 2]


def test_round_trip_returns_the_written_points_velocities_ids_and_widths(tmp_path):
    path = tmp_path / "cache.usdc"
    written = write_cache(path, 4)
    frames = read_usd_frames(path)
    assert sorted(frames) == [0, 1, 2, 3]
    for frame, groups in enumerate(written):
        assert_frame_equal(frames[frame], groups)
        assert frames[frame]["fluid"]["positions"].dtype == np.float32
        assert frames[frame]["fluid"]["ids"].dtype == np.int64


def test_optional_fields_and_default_colours_round_trip(tmp_path):
    path = tmp_path / "cache.usdc"
    n = 7
    rng = np.random.default_rng(3)
    fields = {
        "positions": rng.random((n, 3), dtype=np.float32),
        "velocities": rng.random((n, 3), dtype=np.float32),
        "ids": np.arange(n, dtype=np.int64),
        "widths": rng.random(n, dtype=np.float32),
        "normals": rng.random((n, 3), dtype=np.float32),
        "density": rng.random(n, dtype=np.float32),
        "pressure": rng.random(n, dtype=np.float32),
        "phase": np.arange(n, dtype=np.int32) % 2,
        "colors": rng.random((n, 3), dtype=np.float32),
    }
    plain = {key: fields[key] for key in ("positions", "velocities", "ids", "widths")}
    with UsdCacheWriter(path, fps=24, group_colors={"sand": (1.0, 0.5, 0.0)}) as writer:
        writer.write_frame(0, {"fluid": fields, "sand": plain})
    frame = read_usd_frames(path)[0]
    for key, value in fields.items():
        np.testing.assert_array_equal(frame["fluid"][key], value)
    np.testing.assert_array_equal(frame["sand"]["colors"], np.tile(np.float32([1.0, 0.5, 0.0]), (n, 1)))
    stage = Usd.Stage.Open(str(path))
    primvars = UsdGeom.PrimvarsAPI(stage.GetPrimAtPath("/World/fluid"))
    for name in ("displayColor", "density", "pressure", "phase"):
        assert primvars.GetPrimvar(name).GetInterpolation() == UsdGeom.Tokens.vertex
    extent = np.array(UsdGeom.Points(stage.GetPrimAtPath("/World/fluid")).GetExtentAttr().Get(0))
    half = fields["widths"][:, None] / 2
    np.testing.assert_allclose(extent[0], (fields["positions"] - half).min(axis=0), rtol=1e-6)
    np.testing.assert_allclose(extent[1], (fields["positions"] + half).max(axis=0), rtol=1e-6)


def test_eroding_solids_move_ids_between_prims_unique_per_frame_and_stable_per_particle(tmp_path):
    """Simulation-shaped input: fixed arrays with a phase; 3 solids become fluid each frame."""
    count, frames = 40, 6
    rng = np.random.default_rng(7)
    ids = np.arange(count, dtype=np.int64) * 11 + 5
    phase = np.array([0] * 10 + [1] * 26 + [2] * 4, dtype=np.int32)
    positions = rng.random((count, 3)).astype(np.float32)
    velocities = rng.standard_normal((count, 3)).astype(np.float32)
    truth = []  # per frame: id -> (position, phase)
    path = tmp_path / "erosion.usdc"
    with UsdCacheWriter(path, fps=24) as writer:
        for frame in range(frames):
            fields = {"positions": positions, "velocities": velocities, "ids": ids, "widths": 0.01}
            fields["phase"] = phase
            writer.write_frame(frame, split_by_phase(fields, phase))
            truth.append({int(i): (positions[k].copy(), phase[k]) for k, i in enumerate(ids)})
            positions = positions + velocities / 24
            phase = phase.copy()
            phase[np.flatnonzero(phase == 1)[:3]] = 0  # erosion

    read = read_usd_frames(path)
    assert sorted(read) == list(range(frames))
    moved = 0
    for frame in range(frames):
        fluid, solid = read[frame]["fluid"], read[frame]["solid"]
        assert len(fluid["ids"]) == 10 + 3 * frame and len(solid["ids"]) == 26 - 3 * frame
        all_ids = np.concatenate([fluid["ids"], solid["ids"]])
        assert len(np.unique(all_ids)) == len(all_ids) == 36  # unique, inactive ones left out
        for group, group_phase in ((fluid, 0), (solid, 1)):
            np.testing.assert_array_equal(group["phase"], group_phase)
            for particle_id, position in zip(group["ids"], group["positions"], strict=True):
                expected_position, expected_phase = truth[frame][int(particle_id)]
                assert expected_phase == group_phase
                np.testing.assert_array_equal(position, expected_position)
        if frame:
            moved += len(np.intersect1d(read[frame - 1]["solid"]["ids"], fluid["ids"]))
    assert moved == 3 * (frames - 1)


def test_stage_metadata_is_explicit_and_end_time_follows_the_frames(tmp_path):
    path = tmp_path / "cache.usdc"
    writer = UsdCacheWriter(path, fps=30, start_frame=10, up_axis="Z", meters_per_unit=0.01)
    stage = Usd.Stage.Open(str(path))  # valid before any frame
    assert stage.GetDefaultPrim().GetPath() == Sdf.Path("/World")
    assert stage.GetStartTimeCode() == stage.GetEndTimeCode() == 10
    del stage  # a live stage keeps serving the root it loaded; reopen after the writer is done
    for frame in range(10, 13):
        writer.write_frame(frame, make_frame(frame - 10))
        layer = Sdf.Layer.OpenAsAnonymous(str(path))
        assert layer.endTimeCode == frame
    writer.close()

    stage = Usd.Stage.Open(str(path))
    root = stage.GetRootLayer()
    for key in ("metersPerUnit", "upAxis", "timeCodesPerSecond", "framesPerSecond"):
        assert root.pseudoRoot.HasInfo(key), key  # authored, not fallbacks
    assert UsdGeom.GetStageMetersPerUnit(stage) == pytest.approx(0.01)
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert stage.GetTimeCodesPerSecond() == 30 and stage.GetFramesPerSecond() == 30
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (10, 12)
    assert stage.GetDefaultPrim().GetName() == "World"
    # Lengths are authored in centimetres and read back in metres.
    points = np.array(stage.GetPrimAtPath("/World/fluid").GetAttribute("points").Get(11))
    np.testing.assert_allclose(points, make_frame(1)["fluid"]["positions"] * 100, rtol=1e-6)
    read = read_usd_frames(path)
    assert sorted(read) == [10, 11, 12]
    np.testing.assert_allclose(read[11]["fluid"]["positions"], make_frame(1)["fluid"]["positions"], rtol=1e-6)


@pytest.mark.parametrize("layout", ["clips", "single"])
def test_exception_inside_with_block_leaves_exactly_the_completed_frames(tmp_path, layout):
    path = tmp_path / "cache.usdc"
    with pytest.raises(RuntimeError, match="blow-up"):
        with UsdCacheWriter(path, fps=24, layout=layout) as writer:
            for frame in range(5):
                if frame == 3:
                    raise RuntimeError("simulated blow-up")
                writer.write_frame(frame, make_frame(frame))
    frames = read_usd_frames(path)
    assert sorted(frames) == [0, 1, 2]
    for frame in range(3):
        assert_frame_equal(frames[frame], make_frame(frame))
    if layout == "clips":
        _assert_stage_names_only_existing_frames(path, 3)
    else:  # closed on the way out, so flattened: one file
        assert sorted(p.name for p in tmp_path.iterdir()) == ["cache.usdc"]


def _writer_process(
    path: Path, count: int, frames: int, layout: str = "clips", close: bool = False
) -> subprocess.Popen:
    """A writer in a child process: makes all its frames first (so a kill lands in the writing),
    prints each frame it finished, then (``close``: prints "closing", closes the writer and prints
    "closed") parks, to be killed."""
    script = FRAME_SOURCE + textwrap.dedent(
        f"""
        import sys
        from warp_erosion.output import UsdCacheWriter
        inputs = [make_frame(frame, count={count}) for frame in range({frames})]
        writer = UsdCacheWriter({str(path)!r}, fps=24, layout={layout!r})
        print("ready", flush=True)
        for frame, groups in enumerate(inputs):
            writer.write_frame(frame, groups)
            print(frame, flush=True)
        if {close}:
            print("closing", flush=True)
            writer.close()
            print("closed", flush=True)
        sys.stdin.read()  # parked; killed here
        """
    )
    env = {**os.environ, "PYTHONPATH": str(REPO_ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.Popen(
        [sys.executable, "-c", script], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env
    )


def _kill(process: subprocess.Popen) -> list[str]:
    process.send_signal(signal.SIGKILL)
    process.wait(timeout=10)
    assert process.returncode == -signal.SIGKILL
    return process.stdout.read().split()


def test_sigkill_between_frames_leaves_exactly_the_completed_frames(tmp_path):
    path = tmp_path / "killed.usdc"
    process = _writer_process(path, count=30, frames=4)
    try:
        lines = [process.stdout.readline().strip() for _ in range(5)]
        assert lines == ["ready", "0", "1", "2", "3"]
    finally:
        assert _kill(process) == []
    frames = read_usd_frames(path)
    assert sorted(frames) == [0, 1, 2, 3]
    _assert_stage_names_only_existing_frames(path, 4)
    for frame in range(4):
        assert_frame_equal(frames[frame], make_frame(frame, count=30))


@pytest.mark.parametrize(
    "layout, delay",
    [("clips", d) for d in (0.0, 0.011, 0.023, 0.047, 0.083)] + [("single", d) for d in (0.0, 0.023, 0.083)],
)
def test_sigkill_during_a_frame_leaves_a_valid_prefix_of_frames(tmp_path, layout, delay):
    """For either layout: a "single" cache streams like "clips" until it closes."""
    path = tmp_path / "killed.usdc"
    count = 200_000  # frames of ~7 MB, a few ms each to write, so the kill lands inside a write
    process = _writer_process(path, count=count, frames=12, layout=layout)
    try:
        assert process.stdout.readline().strip() == "ready"
        assert process.stdout.readline().strip() == "0"
        time.sleep(delay)
    finally:
        printed = 1 + len(_kill(process))
    frames = read_usd_frames(path)
    # Every frame reported done is there; at most the one whose print the kill beat is there too.
    assert sorted(frames) == list(range(len(frames)))
    assert printed <= len(frames) <= printed + 1
    _assert_stage_names_only_existing_frames(path, len(frames))
    assert_frame_equal(frames[len(frames) - 1], make_frame(len(frames) - 1, count=count))


@pytest.mark.parametrize("delay", [0.0, 0.02, 0.06, 0.15])
def test_sigkill_while_a_single_cache_is_flattened_loses_no_frame(tmp_path, delay):
    """The flattened file replaces the streaming root in one os.replace: killed at any moment of
    close(), the file opens with every frame (through its frame layers, or on its own)."""
    path = tmp_path / "killed.usdc"
    count, frame_count = 200_000, 6  # ~40 MB to flatten: a kill lands inside it
    process = _writer_process(path, count=count, frames=frame_count, layout="single", close=True)
    try:
        lines = [process.stdout.readline().strip() for _ in range(frame_count + 2)]
        assert lines[-1] == "closing"
        time.sleep(delay)
    finally:
        closed = _kill(process) == ["closed"]
    frames = read_usd_frames(path)
    assert sorted(frames) == list(range(frame_count))
    assert_frame_equal(frames[frame_count - 1], make_frame(frame_count - 1, count=count))
    if closed:
        assert sorted(p.name for p in tmp_path.iterdir()) == ["killed.usdc"]


def test_nan_or_inf_input_raises_and_writes_nothing(tmp_path):
    path = tmp_path / "cache.usdc"
    writer = UsdCacheWriter(path, fps=24)
    writer.write_frame(0, make_frame(0))
    bad = make_frame(1)
    bad["solid"]["positions"] = bad["solid"]["positions"].copy()
    bad["solid"]["positions"][5, 1] = np.nan
    with pytest.raises(ValueError, match=r"group 'solid' field 'positions'.*non-finite.*index 5"):
        writer.write_frame(1, bad)
    bad = make_frame(1)
    bad["fluid"]["velocities"] = bad["fluid"]["velocities"].copy()
    bad["fluid"]["velocities"][2] = np.inf
    with pytest.raises(ValueError, match="'velocities'.*non-finite"):
        writer.write_frame(1, bad)
    with pytest.raises(ValueError, match="width"):
        writer.write_frame(1, {"fluid": {**make_frame(1)["fluid"], "widths": np.float64("nan")}})
    with pytest.raises(ValueError, match="non-finite"):
        writer.add_mesh("terrain", np.full((3, 3), np.nan), np.array([[0, 1, 2]]))
    assert not writer._frame_path(1).exists()
    assert sorted(read_usd_frames(path)) == [0]
    writer.write_frame(1, make_frame(1))  # the writer is still usable
    writer.close()
    assert sorted(read_usd_frames(path)) == [0, 1]


def test_bad_frame_numbers_and_field_names_are_rejected_with_a_hint(tmp_path):
    with UsdCacheWriter(tmp_path / "cache.usdc", fps=24) as writer:
        with pytest.raises(ValueError, match="expected frame 0"):
            writer.write_frame(1, make_frame(0))
        frame = make_frame(0)
        frame["fluid"]["velocity"] = frame["fluid"].pop("velocities")
        with pytest.raises(ValueError, match="did you mean 'velocities'"):
            writer.write_frame(0, frame)
        with pytest.raises(ValueError, match="missing required fields"):
            writer.write_frame(0, {"fluid": {"positions": np.zeros((2, 3))}})
        with pytest.raises(ValueError, match="shape"):
            writer.write_frame(0, {"fluid": {**make_frame(0)["fluid"], "ids": np.arange(3)}})
    with pytest.raises(ValueError, match="did you mean 'usda'"):
        UsdCacheWriter(tmp_path / "cache.usd", fps=24, file_format="usdaa")
    with pytest.raises(ValueError, match="did you mean 'single'"):
        UsdCacheWriter(tmp_path / "cache.usdc", fps=24, layout="singel")


def test_usda_on_request_writes_text_layers_that_round_trip(tmp_path):
    for path, kwargs in ((tmp_path / "a.usda", {}), (tmp_path / "b.usd", {"file_format": "usda"})):
        written = write_cache(path, 2, **kwargs)
        assert path.read_bytes().startswith(b"#usda")
        frame_files = sorted((tmp_path / f"{path.stem}_frames").glob(f"{path.stem}.0*.usda"))
        assert len(frame_files) == 2 and all(f.read_bytes().startswith(b"#usda") for f in frame_files)
        frames = read_usd_frames(path)
        for frame, groups in enumerate(written):
            assert_frame_equal(frames[frame], groups)
    write_cache(tmp_path / "c.usdc", 1)
    assert (tmp_path / "c.usdc").read_bytes().startswith(b"PXR-USDC")


def test_empty_and_missing_groups_are_written_as_valid_empty_arrays(tmp_path):
    path = tmp_path / "cache.usdc"
    with UsdCacheWriter(path, fps=24) as writer:
        writer.write_frame(0, make_frame(0))
        empty = {"positions": np.zeros((0, 3)), "velocities": np.zeros((0, 3)), "ids": np.zeros(0, np.int64)}
        writer.write_frame(1, {"fluid": {**empty, "widths": 0.01}})  # "solid" left out
    frames = read_usd_frames(path)
    for group in ("fluid", "solid"):
        fields = frames[1][group]
        assert fields["positions"].shape == (0, 3) and fields["velocities"].shape == (0, 3)
        assert fields["ids"].shape == (0,) and fields["widths"].shape == (0,)
        assert fields["colors"].shape == (0, 3)
    stage = Usd.Stage.Open(str(path))
    extent = np.array(UsdGeom.Points(stage.GetPrimAtPath("/World/solid")).GetExtentAttr().Get(1))
    assert np.isfinite(extent).all() and (extent[0] > extent[1]).all()  # USD's empty box


def test_root_layer_size_does_not_grow_with_the_frame_count(tmp_path):
    """The per-frame cost must stay constant for long runs: the root is rewritten, not appended to."""
    path = tmp_path / "cache.usdc"
    sizes = []
    with UsdCacheWriter(path, fps=24) as writer:
        for frame in range(40):
            writer.write_frame(frame, make_frame(frame % 3, count=20))
            sizes.append(path.stat().st_size)
    assert max(sizes) - min(sizes) <= 16
    assert sorted(read_usd_frames(path)) == list(range(40))


def test_static_mesh_is_written_with_its_topology_and_transform(tmp_path):
    path = tmp_path / "cache.usdc"
    vertices = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=np.float64)
    transform = np.eye(4)
    transform[:3, 3] = [2.0, 3.0, 4.0]
    with UsdCacheWriter(path, fps=24) as writer:
        writer.add_mesh("box_floor", vertices, np.array([[0, 1, 2, 3]]), transform=transform)
        writer.write_frame(0, make_frame(0))
        with pytest.raises(ValueError, match="already used"):
            writer.add_mesh("fluid", vertices, np.array([[0, 1, 2]]))
    stage = Usd.Stage.Open(str(path))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/box_floor"))
    assert list(mesh.GetFaceVertexCountsAttr().Get()) == [4]
    assert list(mesh.GetFaceVertexIndicesAttr().Get()) == [0, 1, 2, 3]
    np.testing.assert_array_equal(np.array(mesh.GetPointsAttr().Get()), vertices)
    world = mesh.ComputeLocalToWorldTransform(Usd.TimeCode.Default())
    assert world.Transform(Gf.Vec3d(1, 1, 0)) == Gf.Vec3d(3, 4, 4)
    assert "box_floor" not in read_usd_frames(path)[0]


def test_a_new_writer_replaces_an_earlier_cache_at_the_same_path(tmp_path):
    path = tmp_path / "cache.usdc"
    write_cache(path, 5)
    frames_dir = tmp_path / "cache_frames"
    (frames_dir / "cache.000007.tmp123.AbCdEf").write_bytes(b"half a file")  # a killed write
    (tmp_path / "cache.tmp123.usdc").write_bytes(b"half a root")
    (frames_dir / "notes.txt").write_text("not ours")
    written = write_cache(path, 2)
    frames = read_usd_frames(path)
    assert sorted(frames) == [0, 1]
    assert_frame_equal(frames[1], written[1])
    assert sorted(p.name for p in frames_dir.iterdir()) == [
        "cache.000000.usdc",
        "cache.000001.usdc",
        "manifest.usda",
        "notes.txt",
    ]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cache.usdc", "cache_frames"]


# ---------------------------------------------------------------- layouts and resume


def test_a_single_cache_copied_alone_opens_with_every_frame_and_a_clips_root_does_not(tmp_path):
    written = {
        layout: write_cache(tmp_path / f"{layout}.usdc", 4, layout=layout) for layout in ("single", "clips")
    }
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clips.usdc", "clips_frames", "single.usdc"]
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    for layout in ("single", "clips"):
        shutil.copy(tmp_path / f"{layout}.usdc", elsewhere / f"{layout}.usdc")
    frames = read_usd_frames(elsewhere / "single.usdc")
    assert sorted(frames) == [0, 1, 2, 3]
    for frame, groups in enumerate(written["single"]):
        assert_frame_equal(frames[frame], groups)
    layers, _, unresolved = UsdUtils.ComputeAllDependencies(str(elsewhere / "single.usdc"))
    assert [Path(layer.realPath).name for layer in layers] == ["single.usdc"] and unresolved == []
    assert read_usd_frames(elsewhere / "clips.usdc") == {}  # its data stayed in clips_frames/


@pytest.mark.parametrize(
    "layout, closed",
    [("single", True), ("single", False), ("clips", True)],
    ids=["single", "killed", "clips"],
)
def test_resume_continues_either_layout_after_the_kept_frame_and_drops_later_ones(tmp_path, layout, closed):
    """``closed=False``: the first writer never closed (a SIGKILL), so a "single" cache is still
    streaming; resumed, it ends as one flattened file all the same."""
    path = tmp_path / "cache.usdc"
    first = UsdCacheWriter(path, fps=24, layout=layout)
    for frame in range(5):
        first.write_frame(frame, make_frame(frame))
    if closed:
        first.close()
    (tmp_path / "cache_frames").mkdir(exist_ok=True)
    (tmp_path / "cache_frames" / "cache.000005.tmp123.AbCdEf").write_bytes(b"half a frame")  # a kill
    (tmp_path / "cache.tmp123.usdc").write_bytes(b"half a root")
    with UsdCacheWriter(path, fps=24, layout=layout, resume_after=2) as writer:
        assert writer.next_frame == 3
        assert sorted(read_usd_frames(path)) == [0, 1, 2]  # the later frames are gone already
        for frame in range(3, 6):
            writer.write_frame(frame, make_frame(frame + 7))
    frames = read_usd_frames(path)
    assert sorted(frames) == list(range(6))
    for frame in range(6):
        assert_frame_equal(frames[frame], make_frame(frame if frame < 3 else frame + 7))
    expected = ["cache.usdc"] if layout == "single" else ["cache.usdc", "cache_frames"]
    assert sorted(p.name for p in tmp_path.iterdir()) == expected  # the temporaries are gone too
    if layout == "clips":
        assert sorted(p.name for p in (tmp_path / "cache_frames").iterdir()) == [
            f"cache.00000{f}.usdc" for f in range(6)
        ] + ["manifest.usda"]
    assert writer.files == [path] if layout == "single" else len(writer.files) == 1 + 1 + 6
    with pytest.raises(ValueError, match=r"after frame 7: frames \[6, 7\] are missing"):
        UsdCacheWriter(path, fps=24, layout=layout, resume_after=7)


def test_the_summary_line_names_the_layout_and_its_files(tmp_path):
    clips = UsdCacheWriter(tmp_path / "a.usdc", fps=24, layout="clips")
    single = UsdCacheWriter(tmp_path / "b.usdc", fps=24, layout="single")
    for writer in (clips, single):
        writer.add_mesh("box", np.eye(3), np.array([[0, 1, 2]]))
        for frame in range(3):
            writer.write_frame(frame, make_frame(frame))
    assert single.describe() == (
        'b.usdc + b_frames/: 3 frames, flattened into one file when the run ends (usd_layout = "single")'
    )
    for writer in (clips, single):
        writer.close()
    assert clips.describe() == (
        'a.usdc + a_frames/: 3 frames, one layer per frame joined by value clips (usd_layout = "clips"; copy both)'
    )
    assert single.describe() == 'b.usdc: one self-contained file, 3 frames (usd_layout = "single")'
    assert [p.name for p in clips.files] == ["a.usdc", "manifest.usda", "a.static.usdc"] + [
        f"a.00000{f}.usdc" for f in range(3)
    ]
    assert all(p.is_file() for p in clips.files) and single.files == [tmp_path / "b.usdc"]


def test_usd_layout_is_a_scene_key_that_defaults_to_one_file():
    minimal = {"fluid": {"block": [{"lower": [0, 0, 0], "upper": [0.1, 0.1, 0.1]}]}}
    assert load_scene_config(minimal).output.usd_layout == "single"
    assert load_scene_config({**minimal, "output": {"usd_layout": "clips"}}).output.usd_layout == "clips"
    with pytest.raises(SceneError, match=r'\[output\].usd_layout = "singel".*did you mean "single"'):
        load_scene_config({**minimal, "output": {"usd_layout": "singel"}})
