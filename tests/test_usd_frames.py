"""A simulation's USD cache: each solid object its own points prim beside its mesh, primvars that
carry the erosion state of each frame in both layouts, a resumed run's cache equal to an
uninterrupted one's, and valid, distinct prim names."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp
from pxr import Sdf, Usd, UsdGeom
from usd_harness import validation_problems

from warp_erosion.config import load_scene_config
from warp_erosion.model import FLUID, SOLID
from warp_erosion.output import (
    NpzFrameWriter,
    UsdFrameWriter,
    read_usd_frames,
    resume,
    solid_groups,
    writers_for,
)
from warp_erosion.output.usd_frames import object_prim_names
from warp_erosion.scene import Scene
from warp_erosion.solver import Simulation

DEVICES = ["cpu"] + (["cuda:0"] if wp.is_cuda_available() else [])
# A fluid layer shearing over an eroding slab (eroded samples detach within 3 frames) beside a rock
# that does not erode and whose name is no USD identifier.
SCENE = {
    "name": "objects",
    "simulation": {"fps": 200, "gravity": [0.0, 0.0, 0.0], "time_step": 0.0002},
    "domain": {"lower": [-1, -1, -1], "upper": [1, 1, 1], "walls": "none"},
    "fluid": {
        "spacing": 0.02,
        "viscosity": 0.1,
        "block": [{"lower": [-0.1, 0.0, -0.1], "upper": [0.1, 0.06, 0.1], "velocity": [1.0, 0.0, 0.0]}],
    },
    "solid": [
        {
            "name": "slab",
            "mesh": "box",
            "scale": [0.3, 0.06, 0.3],
            "translation": [0.0, -0.03, 0.0],
            "erosion_rate": 16.0,  # the top layer detaches in frame 2 (τ = μ du/dy ≈ 10 Pa here)
            "critical_stress": 5.0,
        },
        {"name": "rock #2", "mesh": "box", "scale": [0.05, 0.05, 0.05], "translation": [0.3, 0.2, 0.0]},
    ],
    "output": {"usd": "objects.usdc"},
}
OBJECT_PRIMS = ["slab", "rock__2"]


def _simulation(device: str, **output) -> Simulation:
    data = {**SCENE, "output": {**SCENE["output"], **output}}
    return Simulation(Scene(load_scene_config(data), device=device), device)


@pytest.fixture(scope="module", params=DEVICES)
def simulated(request, tmp_path_factory):
    """3 frames of SCENE with NPZ frames and both USD layouts written side by side."""
    out = tmp_path_factory.mktemp("objects")
    sim = _simulation(request.param)
    single = UsdFrameWriter(out / "single.usdc", sim, layout="single")
    clips = UsdFrameWriter(out / "clips.usdc", sim, layout="clips")
    sim.run(frames=3, writers=[NpzFrameWriter(out / "frames"), single, clips])
    return out, sim, {"single": single, "clips": clips}


def test_each_solid_object_is_its_own_points_prim_beside_its_mesh(simulated):
    out, _, writers = simulated
    assert not (out / "single_frames").exists() and (out / "clips_frames").is_dir()
    for layout, writer in writers.items():
        stage = Usd.Stage.Open(str(writer.path))
        types = {prim.GetName(): prim.GetTypeName() for prim in stage.GetPrimAtPath("/World").GetChildren()}
        assert types == {
            "fluid": "Points",
            "slab": "Points",
            "rock__2": "Points",
            "slab_mesh": "Mesh",
            "rock__2_mesh": "Mesh",
        }, layout
        expected = {"fluid": {"density", "pressure", "phase", "origin_object"}}
        expected |= dict.fromkeys(OBJECT_PRIMS, {"remaining", "object_id", "phase"})
        for name, primvars in expected.items():
            api = UsdGeom.PrimvarsAPI(stage.GetPrimAtPath(f"/World/{name}"))
            for primvar in primvars:
                assert api.GetPrimvar(primvar).GetInterpolation() == UsdGeom.Tokens.vertex, (layout, name)
        assert validation_problems(writer.path) == [], layout
        assert writer.object_prims == OBJECT_PRIMS


def test_primvars_carry_the_erosion_state_of_each_npz_frame_in_both_layouts(simulated):
    out, sim, writers = simulated
    for layout, writer in writers.items():
        frames = read_usd_frames(writer.path)
        assert sorted(frames) == [0, 1, 2, 3], layout
        for frame, groups in frames.items():
            with np.load(out / "frames" / f"frame_{frame:05d}.npz") as npz:
                state = {key: npz[key] for key in npz.files}
            fluid = state["phase"] == FLUID
            np.testing.assert_array_equal(groups["fluid"]["ids"], state["ids"][fluid])
            np.testing.assert_array_equal(groups["fluid"]["origin_object"], state["object_id"][fluid])
            np.testing.assert_array_equal(groups["fluid"]["density"], state["density"][fluid])
            assert sorted(solid_groups(groups)) == sorted(OBJECT_PRIMS)
            for k, name in enumerate(OBJECT_PRIMS):
                mine = (state["phase"] == SOLID) & (state["object_id"] == k)
                for key in ("ids", "positions", "remaining", "normals"):
                    np.testing.assert_array_equal(
                        groups[name][key], state[key][mine], err_msg=f"{layout} {name}"
                    )
                assert (groups[name]["object_id"] == k).all() and (groups[name]["phase"] == SOLID).all()
        first, last = frames[0], frames[3]
        assert (first["fluid"]["origin_object"] == -1).all()
        assert np.count_nonzero(last["fluid"]["origin_object"] == 0) == sim.detached_count > 0
        assert last["slab"]["remaining"].min() < 1.0 and (last["rock__2"]["remaining"] == 1.0).all()
        detached = last["fluid"]["ids"][last["fluid"]["origin_object"] == 0]
        assert np.isin(detached, first["slab"]["ids"]).all()  # the same ids, moved between prims
    assert writers["single"].files == [writers["single"].path]
    assert len(writers["clips"].files) == 1 + 2 + 4  # root, manifest, mesh layer, 4 frames


@pytest.mark.parametrize("layout", ["single", "clips"])
def test_resumed_simulation_writes_the_cache_of_an_uninterrupted_run(tmp_path, layout):
    whole, split = tmp_path / "whole", tmp_path / "split"
    sim = _simulation("cpu", usd_layout=layout)
    sim.run(frames=4, writers=writers_for(sim, whole))
    sim = _simulation("cpu", usd_layout=layout)
    sim.run(frames=2, writers=writers_for(sim, split))
    sim = _simulation("cpu", usd_layout=layout)
    resume(sim, split)
    assert sim.frame == 2
    sim.run(frames=2, writers=writers_for(sim, split, resume=True))
    a, b = read_usd_frames(whole / "objects.usdc"), read_usd_frames(split / "objects.usdc")
    assert sorted(a) == sorted(b) == [0, 1, 2, 3, 4]
    for frame in a:
        assert sorted(a[frame]) == sorted(b[frame]) == sorted(["fluid", *OBJECT_PRIMS])
        for group, fields in a[frame].items():
            assert sorted(fields) == sorted(b[frame][group])
            for key, value in fields.items():
                np.testing.assert_array_equal(value, b[frame][group][key], err_msg=f"{frame} {group} {key}")
    assert (split / "objects_frames").exists() == (layout == "clips")


def test_object_prim_names_are_valid_usd_names_distinct_from_each_other_and_the_fluid():
    names = object_prim_names(["bunny", "rock #2", "fluid", "2nd", "bunny", "bunny_mesh", "", "ü"])
    assert names == ["bunny", "rock__2", "fluid_1", "_2nd", "bunny_1", "bunny_mesh_1", "solid", "_"]
    every = ["fluid", *names, *(n + "_mesh" for n in names)]
    assert len(set(every)) == len(every) and all(Sdf.Path.IsValidIdentifier(n) for n in every)
