"""The accuracy and stability studies (warp_erosion.study): metrics, and a fast subset of the
runs with asserted bounds. The full studies are `python -m warp_erosion.study accuracy|stability`."""

import json
import math
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from warp_erosion import study
from warp_erosion.config import load_scene_config
from warp_erosion.errors import InputError

ROOT = Path(__file__).resolve().parent.parent


def test_pareto_front_keeps_exactly_the_undominated_points():
    costs = [1.0, 2.0, 3.0, 4.0, 2.0, math.nan, 2.0]
    errors = [5.0, 3.0, 3.0, 1.0, 4.0, 0.1, 3.0]
    mask = study.pareto_front(costs, errors)
    # (3, 3) is dominated by (2, 3); (2, 4) by (2, 3); the NaN cost is never optimal; the two
    # equal points (2, 3) do not dominate each other.
    assert mask.tolist() == [True, True, False, True, False, False, True]


def test_surge_front_ignores_a_particle_thrown_ahead_and_drops_above_the_floor():
    spacing = 0.01
    ix, iy, iz = np.meshgrid(np.arange(20), np.arange(10), np.arange(6), indexing="ij")
    column = (np.stack([ix, iy, iz], axis=-1).reshape(-1, 3) + 0.5) * spacing  # front at x = 0.195
    splash = np.array([[0.6, 0.005, 0.03], [0.9, 0.3, 0.03]])  # one on the floor, one in the air
    x = np.vstack([column, splash])
    assert x[:, 0].max() == pytest.approx(0.9)
    assert study.surge_front(x, spacing) == pytest.approx(0.195, abs=1e-9)


def test_binomial_mean_absolute_deviation_matches_the_sum_over_outcomes():
    n = 30
    p = np.array([0.01, 0.13, 0.5, 0.9])
    k = np.arange(n + 1)
    log_choose = np.array([math.lgamma(n + 1) - math.lgamma(j + 1) - math.lgamma(n - j + 1) for j in k])
    brute = [
        np.sum(np.exp(log_choose + k * np.log(q) + (n - k) * np.log1p(-q)) * np.abs(k - n * q)) for q in p
    ]
    np.testing.assert_allclose(study.binomial_mean_absolute_deviation(n, p), brute, rtol=1e-10)


def test_random_surface_samples_sit_on_the_ideal_sampler_floor(device):
    row = study.run_sampling(20_000, "random", device=device, repeats=2)
    assert row["triangles"] == 12200
    assert 0.95 < row["ratio"] < 1.05  # measured: 1.00 at N = 1e3 ... 1e7


def test_compressive_internal_energy_is_zero_below_rest_density_and_matches_the_integral():
    cfg = load_scene_config({"fluid": {"block": [{"lower": [0, 0, 0], "upper": [0.1, 0.1, 0.1]}]}})
    rho0, c = cfg.fluid.rest_density, cfg.fluid.sound_speed
    rho = np.array([0.8 * rho0, rho0, 1.01 * rho0])
    e = study.internal_energy(rho, cfg)
    assert e[0] == 0.0 and e[1] == 0.0
    grid = np.linspace(rho0, 1.01 * rho0, 20001)
    p = rho0 * c**2 / 7.0 * ((grid / rho0) ** 7 - 1.0)
    assert e[2] == pytest.approx(np.trapezoid(p / grid**2, grid), rel=1e-6)


def test_spiky_gradient_moment_tends_to_one_with_more_neighbours():
    assert study.spiky_gradient_moment(2.0) == pytest.approx(0.947, abs=1e-3)
    assert study.spiky_gradient_moment(4.0) == pytest.approx(1.0, abs=5e-3)
    assert study.spiky_gradient_moment(1.2) < 0.5


def test_report_keeps_the_other_devices_section(tmp_path):
    path = tmp_path / "report.md"
    study.write_report(path, "# Title\n", "## CPU\ncpu table\n", "cpu")
    study.write_report(path, "# Title\n", "## CUDA\ncuda table\n", "cuda")
    path.write_text(path.read_text() + "\n## Notes\nmeasured by hand\n")
    text = path.read_text().replace("<!-- study:cpu:end -->\n", "<!-- study:cpu:end -->\n\nA note between.\n")
    path.write_text(text)
    study.write_report(path, "# New title\n", "## CPU\nnew cpu table\n", "cpu")
    text = path.read_text()
    assert text.startswith("# New title")
    assert "new cpu table" in text and "cuda table" in text and "\ncpu table" not in text
    assert text.endswith("## Notes\nmeasured by hand\n")  # notes after the sections are kept
    # and so are notes between them, where they stood: the next run rewrites only its section
    assert text.index("new cpu table") < text.index("A note between.") < text.index("cuda table")
    study.write_report(path, "# New title\n", "## CPU\nnew cpu table\n", "cpu")
    assert path.read_text() == text
    study.write_report(path, "# New title\n", "## Analytic\nrows\n", "analytic_cpu")
    again = path.read_text()
    assert again.count("<!-- study:analytic_cpu:begin -->") == 1 and again.endswith("measured by hand\n")
    assert again.index("cuda table") < again.index("## Analytic") < again.index("## Notes")


def test_martin_moyce_reference_has_both_series(monkeypatch):
    monkeypatch.delenv("WARP_EROSION_DATA", raising=False)
    path = study.find_reference_data()
    assert path == ROOT / "warp_erosion" / "study" / "data" / "martin_moyce_1952.csv"
    assert "doi:10.1098/rsta.1952.0006" in path.read_text(encoding="utf-8")  # the file cites its source
    data = study.load_martin_moyce()
    assert sorted(data) == ["a=1.125in", "a=2.25in"]
    assert [len(t) for t, _ in data.values()] == [15, 10]
    assert all(np.all(np.diff(t) > 0) for t, _ in data.values())
    assert data["a=2.25in"][1][0] == 1.217  # Z at the first measured T = 0.832


def test_martin_moyce_data_loads_from_an_installed_wheel(tmp_path):
    # Build a wheel from the sources, install it into a folder and read the data from there,
    # away from the repository: the study needs nothing beside the installed package.
    src = tmp_path / "src"
    src.mkdir()
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    folders = {"warp_erosion", *config["tool"]["setuptools"]["package-dir"].values()}
    for name in ["pyproject.toml", "README.md", *sorted(folders)]:
        copy = subprocess.run(["cp", "-r", str(ROOT / name), str(src / name)], capture_output=True, text=True)
        assert copy.returncode == 0, copy.stderr
    pip = [sys.executable, "-m", "pip", "-q", "--disable-pip-version-check"]
    build = subprocess.run(
        [*pip, "wheel", "--no-deps", "--no-build-isolation", "-w", str(tmp_path / "dist"), str(src)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert build.returncode == 0, build.stderr
    (wheel,) = (tmp_path / "dist").glob("warp_erosion-*.whl")
    site = tmp_path / "site"
    install = subprocess.run(
        [*pip, "install", "--no-deps", "--target", str(site), str(wheel)], capture_output=True, text=True
    )
    assert install.returncode == 0, install.stderr
    env = {k: v for k, v in os.environ.items() if k != "WARP_EROSION_DATA"} | {"PYTHONPATH": str(site)}
    code = (
        "import warp_erosion.study as s; print(s.find_reference_data()); print(sorted(s.load_martin_moyce()))"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, env=env, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    path, series = proc.stdout.strip().splitlines()[-2:]
    assert Path(path) == site / "warp_erosion" / "study" / "data" / "martin_moyce_1952.csv"
    assert series == "['a=1.125in', 'a=2.25in']"


def test_reference_data_override_and_bad_files_end_in_one_line(tmp_path, monkeypatch):
    theirs = tmp_path / "theirs"
    theirs.mkdir()
    (theirs / "martin_moyce_1952.csv").write_text("# mine\nseries,T,Z\nx,1.0,2.0\nx,0.5,1.5\n")
    monkeypatch.setenv("WARP_EROSION_DATA", str(theirs))
    data = study.load_martin_moyce()
    assert list(data) == ["x"] and data["x"][0].tolist() == [0.5, 1.0]
    monkeypatch.setenv("WARP_EROSION_DATA", str(tmp_path))
    with pytest.raises(InputError, match=r"WARP_EROSION_DATA=.*: no martin_moyce_1952.csv in that folder"):
        study.find_reference_data()
    monkeypatch.delenv("WARP_EROSION_DATA")
    bad = tmp_path / "bad.csv"
    for text, expected in [
        ("", "expected the header series,T,Z"),
        ("series,t,z\n", "expected the header series,T,Z"),
        ("series,T,Z\n", "no measurements"),
        ("series,T,Z\nx,1.0\n", "line 2: 'x,1.0'; expected series,T,Z"),
        ("# c\nseries,T,Z\nx,1.0,nan\n", "line 3"),
    ]:
        bad.write_text(text)
        with pytest.raises(InputError, match=expected):
            study.load_martin_moyce(bad)


def test_accuracy_command_runs_a_reduced_study_and_writes_its_report(tmp_path, monkeypatch, capsys):
    # `python -m warp_erosion.study accuracy` end to end (data, runs, tables, report), with the
    # --quick plan shrunk to one coarse run per case so that it takes seconds.
    tiny = study.AccuracyPlan(
        eos=("tait",),
        dam_spacings=(0.04,),
        dam_cfls=(0.5,),
        dam_extra=(),
        dam_t_end=1.5,
        hydro_spacings=(0.04,),
        hydro_cfls=(0.5,),
        hydro_relax=0.05,
        hydro_free=0.05,
        sample_counts=(1000,),
        blue_noise_counts=(1000,),
        hydro_corrections=("none", "bonet_lok"),
        dam_no_slip=((0.04, 0.5),),
        dfsph_dam=((0.04, 0.4),),
        dfsph_hydro=((0.04, 0.4),),
    )
    monkeypatch.setattr(study.AccuracyPlan, "quick", staticmethod(lambda: tiny))
    monkeypatch.delenv("WARP_EROSION_DATA", raising=False)
    code = study.main(
        [
            "accuracy",
            "--quick",
            "--device",
            "cpu",
            "--docs",
            str(tmp_path),
            "--json",
            str(tmp_path / "a.json"),
        ]
    )
    out = capsys.readouterr()
    assert code == 0, out.err
    saved = json.loads((tmp_path / "a.json").read_text())
    dam, no_slip, dam_dfsph = saved["results"]["dam_break"]
    assert dam["status"] == "ok" and dam["points"] >= 3 and math.isfinite(dam["mae"])
    assert no_slip["no_slip"] == "floor" and no_slip["status"] == "ok"
    hydro = saved["results"]["hydrostatic"]
    assert [(r["solver"], r["correction"]) for r in hydro] == [
        ("wcsph", "none"),
        ("wcsph", "bonet_lok"),
        ("dfsph", "none"),
    ]
    report = (tmp_path / "accuracy.md").read_text(encoding="utf-8")
    assert "no-slip floor" in report and "∇W bonet_lok" in report and "-dp/dy / ρ0 g" in report
    assert dam["solver"] == "wcsph" and dam_dfsph["solver"] == "dfsph"
    assert dam_dfsph["status"] == "ok" and dam_dfsph["density_iterations"] >= 0
    report = (tmp_path / "accuracy.md").read_text(encoding="utf-8")
    assert "Martin & Moyce" in report and "<!-- study:cpu:begin -->" in report
    # Rows by solver, WCSPH first; DFSPH's iterations in their column, its targets stated.
    hydro_table = report[report.index("### Hydrostatic column") :]
    wcsph_row, _, dfsph_row = (
        line for line in hydro_table.splitlines() if line.startswith(("| wcsph", "| dfsph"))
    )
    assert wcsph_row.startswith("| wcsph") and dfsph_row.startswith("| dfsph")
    assert wcsph_row.rstrip().endswith("| — |") and not dfsph_row.rstrip().endswith("| — |")
    assert "- DFSPH (density error target mean ≤ 0.1%, max ≤ 1%): dam_break 0.04 m" in report


def test_report_lists_rows_by_solver_wcsph_first():
    from warp_erosion.study.report import by_solver

    rows = [{"solver": "dfsph", "n": 0}, {"n": 1}, {"solver": "wcsph", "n": 2}, {"solver": "dfsph", "n": 3}]
    assert [r["n"] for r in by_solver(rows)] == [1, 2, 0, 3]  # a row without a solver is WCSPH's


def test_dam_break_front_within_0_3_of_martin_moyce_at_the_default_resolution(device):
    # scenes/dam_break.toml as it is (spacing 0.01 m, cfl 0.4), run to T = 2.5.
    row = study.run_dam_break(device=device, t_end=2.5)
    assert row["status"] == "ok"
    assert row["spacing"] == 0.01 and row["points"] >= 7
    assert row["mae"] <= 0.3  # measured 0.19 (the surge runs ahead of the experiment)


def test_hydrostatic_column_with_tait_keeps_density_within_one_percent(device):
    row = study.run_hydrostatic(0.02, 0.4, "tait", device=device, relax_time=0.3, free_time=0.3)
    assert row["status"] == "ok"
    assert row["density_error"] <= 0.01
    assert abs(row["height_drift"]) < 0.05  # not the 20% volume loss of a mass/spacing mismatch
    assert row["error"] < 0.5


CHEAP_CASES = [case for case in study.STABILITY_CASES if case.cheap]


@pytest.mark.parametrize("case", CHEAP_CASES, ids=[c.name for c in CHEAP_CASES])
def test_stability_case_ends_in_an_allowed_outcome_with_a_finite_state(case, device):
    row = study.run_stability_case(case, device)
    if case.gains_energy and row["outcome"] != study.NOT_AVAILABLE:
        # A case that switches a default off to show what it is for must be called unstable.
        assert row["outcome"] == study.GAINS_ENERGY, row["message"]
        assert row["energy_gain"] > study.ENERGY_GAIN_LIMIT and "energy rose" in row["message"]
    else:
        allowed = study.ALLOWED_OUTCOMES + ((study.NOT_AVAILABLE,) if case.requires else ())
        assert row["outcome"] in allowed, row["message"]
    if row["outcome"] in (study.STABLE, study.CLAMPED, study.GAINS_ENERGY):
        assert row["finite"] is True, "a run that did not stop left NaN/Inf in its state"
    if row["outcome"] == study.STABLE:  # the verdict uses the energy criterion the report prints
        assert row["energy_gain"] <= study.ENERGY_GAIN_LIMIT, row["message"]


def test_case_names_are_unique_and_feature_keys_are_looked_up_in_the_schema():
    names = [c.name for c in study.STABILITY_CASES]
    assert len(names) == len(set(names))
    assert study.has_config_key("fluid.spacing") and study.has_config_key("simulation")
    assert not study.has_config_key("fluid.no_such_key") and not study.has_config_key("fluid.spacing.x")


def test_help_exits_0_and_names_both_studies():
    proc = subprocess.run(
        [sys.executable, "-m", "warp_erosion.study", "--help"], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    assert "accuracy" in proc.stdout and "stability" in proc.stdout and "--render" in proc.stdout


@pytest.mark.parametrize(
    "argv, expected",
    [
        (["bogus"], "invalid choice: 'bogus'"),
        (["accuracy", "--frobnicate"], "unrecognized arguments: --frobnicate"),
        (["accuracy", "--device", "gpu"], "device 'gpu'"),
        (["accuracy", "--render", "{tmp}/missing.json"], "missing.json"),
        (["stability", "--render", "{tmp}/not_json.json"], "not JSON"),
        (
            ["stability", "--render", "{tmp}/accuracy.json"],
            "holds the 'accuracy' study; expected 'stability'",
        ),
        (["stability", "--render", "{tmp}/keys.json"], "expected the keys study, meta and results"),
        (["stability", "--quick", "--json", "{tmp}/no/such/folder.json"], "does not exist"),
    ],
    ids=["study", "flag", "device", "missing", "not-json", "other-study", "keys", "json-folder"],
)
def test_a_bad_argument_ends_in_one_line_and_exit_2(argv, expected, tmp_path, capsys):
    (tmp_path / "not_json.json").write_text("not json\n", encoding="utf-8")
    (tmp_path / "accuracy.json").write_text(json.dumps({"study": "accuracy", "meta": {}, "results": {}}))
    (tmp_path / "keys.json").write_text(json.dumps({"study": "stability"}))
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    try:
        code = study.main(argv)
    except SystemExit as exc:  # argparse's own errors leave through exit(2)
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2
    lines = [line for line in err.splitlines() if not line.startswith("Warp CUDA warning")]
    assert len(lines) == 1 and lines[0].startswith("error: ") and expected in lines[0], err
    assert "Traceback" not in err


def test_rows_name_how_the_step_was_chosen():
    # The report's dt column says "(adaptive)" for the default time_step = "auto".
    from warp_erosion.study.scenes import dt_mode, study_simulation

    assert dt_mode(study_simulation(study.dam_break_scene(0.04), "cpu")) == "adaptive"
    assert dt_mode(study_simulation(study.dam_break_scene(0.04, time_step=1e-4), "cpu")) == "fixed"


def test_parallel_study_gives_the_serial_results(monkeypatch):
    # The accuracy and stability cases through Ray (warp_erosion.sweep.run_cases, 2 local workers)
    # give the same rows as the serial loop: only the timings differ.
    pytest.importorskip("ray")
    import argparse

    from warp_erosion.study import _parallel_runner

    tiny = study.AccuracyPlan(
        eos=("tait",),
        dam_spacings=(0.04,),
        dam_cfls=(0.5, 0.25),
        dam_extra=(),
        dam_t_end=0.5,
        hydro_spacings=(0.04,),
        hydro_cfls=(0.5,),
        hydro_relax=0.05,
        hydro_free=0.05,
        sample_counts=(500,),
        blue_noise_counts=(),
        dfsph_dam=((0.04, 0.4),),
        dfsph_hydro=(),
    )
    run_all = _parallel_runner(argparse.Namespace(workers=2, address=None), "cpu")
    serial = study.accuracy_study("cpu", tiny, progress=lambda line: None)
    parallel = study.accuracy_study("cpu", tiny, run_all=run_all)

    def untimed(rows):
        return [
            {k: v for k, v in r.items() if "wall" not in k and k != "cpu_s" and "pareto" not in k}
            for r in rows
        ]

    for kind in serial:  # NaN fields (no front reached yet) compare equal too
        np.testing.assert_equal(untimed(parallel[kind]), untimed(serial[kind]), err_msg=kind)
