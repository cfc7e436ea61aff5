"""The solid samples' own fields (kernels/fields.py ``SOLID_ONLY``, 52 B a particle) are
allocated empty in a scene without solid samples and in full in one with them; host copies,
outputs and checkpoints of a fluid-only scene stay complete, and no kernel indexes the empty
arrays (a bounds-checked run, tests/bounds_check.py)."""

import copy
import os
import subprocess
import sys
from pathlib import Path

import bounds_check
import numpy as np
import pytest

import warp_erosion as we
from warp_erosion.config import SceneError
from warp_erosion.kernels.fields import FIELDS, SOLID_ONLY
from warp_erosion.model import size

ROOT = Path(__file__).resolve().parents[1]
ABSENT = {f.name: f.absent for f in FIELDS}


def _with_solid(data: dict) -> dict:
    data = copy.deepcopy(data)
    data["solid"] = [{"mesh": "sphere", "scale": 0.04, "translation": [0.4, 0.05, 0.06], "spacing": 0.02}]
    return data


def test_the_solid_fields_are_empty_without_solid_samples_and_full_with_them(device):
    river = bounds_check.scenes()["river"]
    fluid = we.Simulation(we.load_scene(river, device=device), device=device)
    n = fluid.particle_count
    assert set(SOLID_ONLY) == {
        "boundary_mass",
        "normals",
        "object_id",
        "critical_stress",
        "depth",
        "exposed",
        "remaining",
        "shear_stress",
        "fluid_velocity",
    }
    assert fluid.state.absent >= set(SOLID_ONLY)
    for name in SOLID_ONLY:
        assert getattr(fluid.state, name).shape == (0,), name
        assert getattr(fluid.state.struct, name).shape == (0,), name
    # Host copies read every particle's value of the field: what a fluid particle holds.
    host = fluid.state.numpy(SOLID_ONLY)
    assert host["normals"].shape == (n, 3) and host["normals"].dtype == np.float32
    for name in SOLID_ONLY:
        assert len(host[name]) == n and np.all(host[name] == ABSENT[name]), name
    assert ABSENT["object_id"] == -1 and ABSENT["remaining"] == 1.0
    assert np.all(fluid.sample_spacing() == river["fluid"]["spacing"])

    solid = we.Simulation(we.load_scene(_with_solid(river), device=device), device=device)
    assert solid.features.solids and not solid.state.absent & set(SOLID_ONLY)
    for name in SOLID_ONLY:
        assert getattr(solid.state, name).shape[0] == solid.particle_count, name
    # The estimate counts the 52 B only with solids.
    with_solids = size.option_bytes_per_particle(solid.config) - size.option_bytes_per_particle(fluid.config)
    assert with_solids == 52 + 16


def test_a_fluid_only_checkpoint_round_trips_and_older_ones_still_load(device, tmp_path):
    river = bounds_check.scenes()["river"]  # emitter and sink: the sources' state is saved too
    a = we.Simulation(we.load_scene(river, device=device), device=device)
    a.run(frames=1)
    first = a.state_digest()
    path = tmp_path / "checkpoint.npz"
    np.savez(path, **a.checkpoint())
    saved = np.load(path)
    assert not set(SOLID_ONLY) & set(saved.files)  # nothing of them is saved
    assert {"positions", "phase", "ids", "mass"} <= set(saved.files)

    b = we.Simulation(we.load_scene(river, device=device), device=device)
    b.restore(saved)
    assert b.state_digest() == a.state_digest()
    a.run(frames=1)
    b.run(frames=1)
    assert b.state_digest() == a.state_digest()
    assert a.workspace.sources.budget()["sunk_count"] > 0

    # A checkpoint written with the fields in full (before they were left out) loads.
    older = dict(saved) | a.state.numpy(SOLID_ONLY)
    c = we.Simulation(we.load_scene(river, device=device), device=device)
    c.restore(older)
    assert c.state_digest() == first
    # ... unless one holds what only a solid sample can: then it is not this scene's.
    older["object_id"] = older["object_id"].copy()
    older["object_id"][3] = 0
    with pytest.raises(SceneError, match="checkpoint field object_id holds solid-sample values"):
        c.restore(older)


@pytest.mark.slow
def test_fluid_only_scenes_run_in_bounds_with_warp_bounds_checks():
    # Every kernel compiled in Warp's debug mode (bounds-checked array accesses) over fluid-only
    # scenes with emitters, sinks, periodic axes, XSPH with Akinci tension, DFSPH, and the
    # writers, a checkpoint and its resume: an access to an empty solid field would abort.
    env = os.environ | {"PYTHONPATH": str(ROOT)}
    run = [sys.executable, "tests/bounds_check.py"]
    proc = subprocess.run([*run, "--outputs"], cwd=ROOT, capture_output=True, text=True, timeout=600, env=env)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    for name in bounds_check.scenes():
        assert f"{name}: " in proc.stdout and "in bounds" in proc.stdout, proc.stdout
    assert "emitted" in proc.stdout and "writers, checkpoint and resume in bounds" in proc.stdout
    # The checks do catch it: the sink kernel compiled for a scene with solids, on the same
    # fluid-only state, writes the empty fields and is stopped.
    control = subprocess.run(
        [*run, "--control"], cwd=ROOT, capture_output=True, text=True, timeout=600, env=env
    )
    assert control.returncode != 0 and "Assertion failed" in control.stdout + control.stderr
    assert "went unnoticed" not in control.stdout
