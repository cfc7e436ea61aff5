"""Sweeps on a local Ray of 2 CPU workers: results equal to each scene run alone, blow-ups and
killed workers that do not stop the others, every bad run refused before any starts, --resume.

Ray is started once for the module; each sweep is a few runs of a 277-particle scene for 2 frames.
"""

from __future__ import annotations

import copy
import functools
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

import warp_erosion as we
from warp_erosion import sweep
from warp_erosion.sweep.cli import main

ray = pytest.importorskip("ray")

SCENE = """
name = "tiny"
[simulation]
frames = 2
[domain]
lower = [0.0, 0.0, 0.0]
upper = [0.4, 0.4, 0.4]
[fluid]
spacing = 0.04
sound_speed = 20.0
[[fluid.block]]
lower = [0.0, 0.0, 0.0]
upper = [0.2, 0.2, 0.4]
velocity = [0.5, 0.0, 0.0]
[[solid]]
name = "cube"
mesh = "box"
scale = [0.1, 0.1, 0.1]
translation = [0.3, 0.05, 0.2]
spacing = 0.04
erosion_rate = 2.5
critical_stress = 0.0
[output]
usd = ""
state = true
"""

GRID = """
[sweep]
scene = "tiny.toml"
name = "grid"
[grid]
"solid.0.erosion_rate" = [0.5, 2.5, 10.0]
"fluid.sound_speed" = [20.0, 30.0]
"""


@pytest.fixture(scope="module")
def local_ray():
    """One local Ray of 2 CPU workers for the module (starting one takes ~8 s here)."""
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def _write(folder, name: str, text: str):
    (folder / "tiny.toml").write_text(SCENE)
    path = folder / name
    path.write_text(text)
    return path


def _alone(**overrides) -> tuple[str, np.ndarray]:
    """The tiny scene with ``overrides`` ({"solid.0.erosion_rate": 0.5}) run alone in this
    process: the digest of its final state (RunResult.digest's recipe) and its final positions."""
    data = copy.deepcopy(tomllib.loads(SCENE))
    for dotted, value in overrides.items():
        node = data
        *parents, key = dotted.split(".")
        for part in parents:
            node = node[int(part)] if part.isdigit() else node[part]
        node[key] = value
    sim = we.Simulation(we.load_scene(data, device="cpu"), device="cpu")
    sim.run(frames=2)
    return sim.state_digest()[:16], sim.state.positions.numpy()


def test_a_six_run_sweep_on_two_workers_gives_each_scene_run_alone(local_ray, tmp_path, capsys):
    spec = sweep.load_sweep(_write(tmp_path, "grid.toml", GRID), output=tmp_path / "out")
    rows = sweep.run_sweep(spec, max_retries=1)
    assert [r.run for r in rows] == [run.id for run in spec.runs]
    assert len(rows) == 6 and all(r.status == sweep.DONE for r in rows), [r.line() for r in rows]
    for row in rows:
        rate, speed = row.overrides["solid.0.erosion_rate"], row.overrides["fluid.sound_speed"]
        digest, positions = _alone(**{"solid.0.erosion_rate": rate, "fluid.sound_speed": speed})
        assert row.digest == digest, row.run
        last = np.load(spec.directory / row.run / "frames" / "frame_00002.npz")
        np.testing.assert_array_equal(last["positions"], positions)
        assert row.frames == 2 and row.steps > 0 and row.sim_time == pytest.approx(2 / 30)
        assert row.device.startswith("cpu") and row.resumed_from == 0
    # More erosion for a larger rate at the same sound speed; every fluid compressed a little.
    eroded = {
        (r.overrides["solid.0.erosion_rate"], r.overrides["fluid.sound_speed"]): r.eroded_percent
        for r in rows
    }
    assert 0 < eroded[(0.5, 20.0)] < eroded[(2.5, 20.0)] < eroded[(10.0, 20.0)] < 100
    assert all(0 < r.compression <= r.density_error < 1 for r in rows)
    # A stiffer fluid compresses less, about as Mach² (c 20 → 30 m/s: × 0.44).
    squeeze = {
        (r.overrides["solid.0.erosion_rate"], r.overrides["fluid.sound_speed"]): r.compression for r in rows
    }
    assert all(0.3 < squeeze[(k, 30.0)] / squeeze[(k, 20.0)] < 0.6 for k in (0.5, 2.5, 10.0))
    table = (spec.directory / "results.csv").read_text().splitlines()
    assert table[0].split(",")[:4] == ["run", "solid.0.erosion_rate", "fluid.sound_speed", "status"]
    assert len(table) == 7 and all(",done," in line for line in table[1:])
    markdown = (spec.directory / "results.md").read_text()
    assert markdown.count("| done |") == 6
    shown = capsys.readouterr().out
    assert all(f"{r.run}: done" in shown for r in rows)  # each run's last line, above the bar


def test_a_run_that_blows_up_is_reported_and_the_others_complete(local_ray, tmp_path):
    text = """
[sweep]
scene = "tiny.toml"
[[runs]]
"solid.0.erosion_rate" = 0.5
[[runs]]
"simulation.time_step" = 0.02   # 12 x the acoustic bound: strict is off, so it warns and runs
[[runs]]
"solid.0.erosion_rate" = 10.0
"""
    assert (
        main([str(_write(tmp_path, "blow.toml", text)), "--quiet", "--output", str(tmp_path / "out")]) == 3
    )  # some run did not finish
    rows = list((tmp_path / "out" / "blow" / "results.csv").read_text().splitlines())
    status = [line.split(",")[3] for line in rows[1:]]
    assert status == ["done", "blew up", "done"]
    blown = json.loads(next((tmp_path / "out" / "blow").glob("001_*/result.json")).read_text())["result"]
    assert "simulation blew up at step" in blown["message"] and blown["frames"] < 2
    assert blown["warnings"] == 1  # the fixed step above the bound, in its run.log
    assert "exceeds the stable bound" in next((tmp_path / "out" / "blow").glob("001_*/run.log")).read_text()


def test_a_worker_killed_mid_run_is_retried_and_continues_bit_for_bit(local_ray, tmp_path, monkeypatch):
    spec = sweep.load_sweep(
        _write(tmp_path, "grid.toml", GRID.replace("[0.5, 2.5, 10.0]", "[0.5]")), output=tmp_path / "out"
    )
    victim = spec.runs[1].id
    monkeypatch.setenv(sweep.FAULT_ENV, victim)
    rows = sweep.run_sweep(spec, progress=False, max_retries=2)
    assert [r.status for r in rows] == [sweep.DONE, sweep.DONE]
    killed = rows[1]
    assert killed.resumed_from == 1  # the retry continued from the checkpoint of the first frame
    assert killed.digest == _alone(**{"solid.0.erosion_rate": 0.5, "fluid.sound_speed": 30.0})[0]
    assert rows[0].resumed_from == 0
    assert (spec.directory / f".killed-{victim}").exists()  # the first attempt did die


def test_a_worker_killed_with_no_retries_left_is_an_error_row(local_ray, tmp_path, monkeypatch):
    spec = sweep.load_sweep(
        _write(tmp_path, "grid.toml", GRID.replace("[0.5, 2.5, 10.0]", "[0.5]")), output=tmp_path / "out"
    )
    monkeypatch.setenv(sweep.FAULT_ENV, spec.runs[0].id)
    rows = sweep.run_sweep(spec, progress=False, max_retries=0)
    assert [r.status for r in rows] == [sweep.ERROR, sweep.DONE]
    assert "its worker failed 1 times (retries: 0)" in rows[0].message
    assert rows[0].overrides == {"solid.0.erosion_rate": 0.5, "fluid.sound_speed": 20.0}


def test_every_bad_run_is_refused_in_one_line_before_any_run_starts(tmp_path, capsys):
    text = GRID.replace("[0.5, 2.5, 10.0]", "[0.5, -1.0]").replace("[20.0, 30.0]", "[20.0, 0.0]")
    code = main([str(_write(tmp_path, "bad.toml", text)), "--in-process", "--output", str(tmp_path / "out")])
    assert code == 2
    lines = capsys.readouterr().err.splitlines()
    # runs 001 (sound speed 0), 002 (rate -1) and 003 (both) of the 2 x 2 grid, nothing else
    assert [line.split(": run ")[1].split(":")[0] for line in lines] == [
        "001_erosion_rate=0.5_sound_speed=0",
        "002_erosion_rate=-1_sound_speed=20",
        "003_erosion_rate=-1_sound_speed=0",
    ]
    assert all(line.startswith("error: ") and line.count("\n") == 0 for line in lines)
    assert "fluid.sound_speed=0.0" in lines[0] and "[fluid].sound_speed" in lines[0]
    assert "solid.0.erosion_rate=-1.0" in lines[1] and "[solid][0].erosion_rate" in lines[1]
    assert not (tmp_path / "out").exists()  # no run started, not even a folder

    (tmp_path / "typo.toml").write_text(GRID.replace('"fluid.sound_speed"', '"fluid.sound_sped"'))
    assert main([str(tmp_path / "typo.toml"), "--list"]) == 2
    typo = capsys.readouterr().err.splitlines()
    assert len(typo) == 6 and all("sound_sped" in line for line in typo)
    (tmp_path / "empty.toml").write_text(GRID.replace("[20.0, 30.0]", "[]"))
    assert main([str(tmp_path / "empty.toml")]) == 2
    assert "[grid].fluid.sound_speed = []: expected a non-empty list" in capsys.readouterr().err


def test_resume_keeps_runs_that_ended_and_runs_the_others(local_ray, tmp_path, capsys):
    spec = sweep.load_sweep(
        _write(tmp_path, "grid.toml", GRID.replace("[0.5, 2.5, 10.0]", "[0.5, 2.5]")),
        output=tmp_path / "out",
    )
    first = sweep.run_sweep(spec, progress=False)
    assert [r.status for r in first] == [sweep.DONE] * 4
    again = spec.directory / spec.runs[2].id
    (again / "result.json").unlink()  # as a sweep killed after that run's last frame
    kept = spec.directory / spec.runs[0].id / "frames" / "frame_00002.npz"
    mtime = kept.stat().st_mtime_ns

    with pytest.raises(we.InputError, match="holds 4 runs of an earlier sweep"):
        sweep.run_sweep(spec, progress=False)
    rows = sweep.run_sweep(spec, resume=True, progress=False)
    assert [r.to_dict() for i, r in enumerate(rows) if i != 2] == [
        r.to_dict() for i, r in enumerate(first) if i != 2
    ]
    assert kept.stat().st_mtime_ns == mtime  # not run again
    assert rows[2].resumed_from == 2 and rows[2].digest == first[2].digest  # its checkpoint was complete
    assert "4 runs ended earlier" not in capsys.readouterr().out  # progress=False prints nothing

    # The base scene changed under the same run ids: nothing is kept, no checkpoint continued.
    (tmp_path / "tiny.toml").write_text(SCENE.replace("critical_stress = 0.0", "critical_stress = 0.5"))
    changed = sweep.load_sweep(tmp_path / "grid.toml", output=tmp_path / "out")
    rows = sweep.run_sweep(changed, resume=True, progress=False)
    assert [r.status for r in rows] == [sweep.DONE] * 4 and all(r.resumed_from == 0 for r in rows)
    assert all(new.digest != old.digest for new, old in zip(rows, first, strict=True))


def test_grid_and_runs_combine_and_unquoted_dotted_keys_read_as_paths(tmp_path, capsys):
    text = """
[sweep]
scene = "tiny.toml"
[set]
"simulation.frames" = 1
[grid]
solid.0.erosion_rate = [1.0, 2.0]
[[runs]]
fluid.viscosity = 0.01
[[runs]]
"fluid.viscosity" = 0.02
"fluid.sound_speed" = 25.0
"""
    spec = sweep.load_sweep(_write(tmp_path, "combo.toml", text))
    assert [run.overrides for run in spec.runs] == [
        {"fluid.viscosity": 0.01, "solid.0.erosion_rate": 1.0},
        {"fluid.viscosity": 0.01, "solid.0.erosion_rate": 2.0},
        {"fluid.viscosity": 0.02, "fluid.sound_speed": 25.0, "solid.0.erosion_rate": 1.0},
        {"fluid.viscosity": 0.02, "fluid.sound_speed": 25.0, "solid.0.erosion_rate": 2.0},
    ]
    assert [r.config.solid[0].erosion_rate for r in spec.runs] == [1.0, 2.0, 1.0, 2.0]
    assert [r.config.fluid.sound_speed for r in spec.runs] == [20.0, 20.0, 25.0, 25.0]
    assert all(r.config.simulation.frames == 1 for r in spec.runs)
    assert spec.keys == ["fluid.viscosity", "solid.0.erosion_rate", "fluid.sound_speed"]
    assert len({r.id for r in spec.runs}) == 4
    assert main([str(tmp_path / "combo.toml"), "--list"]) == 0
    listed = capsys.readouterr().out.splitlines()
    assert listed[1:] == [f"  {r.id}" for r in spec.runs] and listed[0].startswith("combo: 4 runs of ")
    assert sweep.load_sweep(tmp_path / "combo.toml").directory == Path("out/sweeps/combo")  # the default


def test_run_cases_gives_the_studies_results_in_order_as_a_serial_run(local_ray):
    from warp_erosion.study import run_sampling

    def particles(scene, device):
        return we.Simulation(we.load_scene(scene, device=device), device=device).particle_count

    cases = [
        (f"N={n}", None, functools.partial(run_sampling, n, "random", repeats=1)) for n in (2000, 500, 1000)
    ]
    cases.append(("tiny", tomllib.loads(SCENE), particles))
    cases.append(("broken", None, functools.partial(run_sampling, 100, "no_such_method", repeats=1)))
    on_ray = sweep.run_cases(cases, progress=False)
    serial = sweep.run_cases(cases, progress=False, in_process=True, device="cpu")
    assert [r["count"] for r in on_ray[:3]] == [2000, 500, 1000]
    assert [r["error"] for r in on_ray[:3]] == [r["error"] for r in serial[:3]]
    assert on_ray[3] == serial[3] == 277
    assert isinstance(on_ray[4], sweep.CaseFailure) and on_ray[4].name == "broken"
    assert on_ray[4].message == serial[4].message


def test_workers_caps_the_runs_in_flight(local_ray):
    import time

    def span(device):
        start = time.time()
        time.sleep(0.4)
        return start, time.time()

    cases = [(f"c{k}", None, span) for k in range(3)]
    one = sweep.run_cases(cases, workers=1, progress=False)
    assert all(a[1] <= b[0] for a, b in zip(one, one[1:], strict=False))  # one after another
    two = sweep.run_cases(cases[:2], workers=2, progress=False)
    assert two[1][0] < two[0][1]  # side by side


def test_without_ray_the_sweep_says_how_to_install_it(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "ray", None)  # import ray → ImportError
    with pytest.raises(we.InputError, match=r"pip install 'warp_erosion\[cluster\]'.*--in-process"):
        sweep.run_cases([("c", None, len)], progress=False)
