"""The accuracy and stability studies (warp_erosion.study): metrics, and a fast subset of the
runs with asserted bounds. The full studies are `python -m warp_erosion.study accuracy|stability`."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from warp_erosion import study
from warp_erosion.config import load_scene_config

needs_reference = pytest.mark.skipif(
    study.find_reference_data() is None,
    reason="martin_moyce_1952.csv not found (shared/data beside the repo, or $WARP_EROSION_DATA)",
)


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
    study.write_report(path, "# New title\n", "## CPU\nnew cpu table\n", "cpu")
    text = path.read_text()
    assert text.startswith("# New title")
    assert "new cpu table" in text and "cuda table" in text and "\ncpu table" not in text


@needs_reference
def test_martin_moyce_reference_has_both_series():
    data = study.load_martin_moyce()
    assert sorted(data) == ["a=1.125in", "a=2.25in"]
    assert all(np.all(np.diff(t) > 0) for t, _ in data.values())


@needs_reference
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
    allowed = study.ALLOWED_OUTCOMES + ((study.NOT_AVAILABLE,) if case.requires else ())
    assert row["outcome"] in allowed, row["message"]
    if row["outcome"] in (study.STABLE, study.CLAMPED):
        assert row["finite"] is True, "a run that did not stop left NaN/Inf in its state"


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
