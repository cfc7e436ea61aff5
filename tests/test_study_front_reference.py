"""The dam-break front of one run against another run's (warp_erosion.study.front_difference),
on synthetic front curves Z(T) whose mean difference is known in closed form."""

import math

import numpy as np
import pytest

from warp_erosion import study


def _row(t, z, z_limit=10.0, **extra):
    return {"T": list(t), "Z": list(z), "z_limit": z_limit} | extra


def test_linear_fronts_give_the_mean_gap_at_the_reference_frames():
    # Reference Z = 1 + T at T = 0, 0.5, ..., 2; the run Z = 1.2 + 1.5 T is sampled only at
    # T = 0, 1, 2, so it is interpolated (exactly: it is linear). At the reference's frames T > 0
    # the gap is 0.2 + 0.5 T = 0.45, 0.7, 0.95, 1.2: mean 0.825 (T = 0 is left out).
    t_ref = np.linspace(0.0, 2.0, 5)
    ref = _row(t_ref, 1.0 + t_ref)
    t = np.array([0.0, 1.0, 2.0])
    run = _row(t, 1.2 + 1.5 * t)
    assert study.front_difference(run, ref) == pytest.approx(0.825, abs=1e-12)
    assert study.front_difference(ref, ref) == 0.0


def test_a_reference_that_ends_before_the_run_is_compared_over_its_own_span():
    # The reference stops at T = 1 (e.g. a finer run to a shorter t_end); the run goes on to
    # T = 3 with a gap that grows after T = 1. Only T = 0.5 and 1 count: gaps 0.1 and 0.1.
    ref = _row([0.0, 0.5, 1.0], [1.0, 1.5, 2.0])
    t = np.linspace(0.0, 3.0, 13)
    run = _row(t, 1.1 + t + 5.0 * np.maximum(t - 1.0, 0.0))
    assert study.front_difference(run, ref) == pytest.approx(0.1, abs=1e-12)


def test_a_run_that_ends_early_counts_only_the_reference_frames_it_reached():
    t_ref = np.linspace(0.0, 2.0, 9)
    ref = _row(t_ref, np.ones_like(t_ref))
    run = _row([0.0, 0.75], [1.3, 1.3])  # e.g. blew up at T = 0.75: frames 0.25, 0.5, 0.75
    assert study.front_difference(run, ref) == pytest.approx(0.3, abs=1e-12)
    assert math.isnan(study.front_difference(_row([0.0, 0.1], [1.0, 1.0]), ref))  # none reached


def test_frames_where_either_front_is_at_its_far_wall_limit_are_left_out():
    t = np.linspace(0.0, 4.0, 9)
    ref = _row(t, 1.0 + t, z_limit=3.9)  # reference at its wall from T = 3 on
    run = _row(t, 1.0 + 1.1 * t, z_limit=3.3)  # run from 1 + 1.1 T >= 3.3, i.e. T >= 2.5 on
    # Left: T = 0.5, 1, 1.5, 2 with gaps 0.1 T: mean 0.125.
    assert study.front_difference(run, ref) == pytest.approx(0.125, abs=1e-12)


def test_self_convergence_is_the_difference_against_the_finest_run_of_each_solver():
    t = np.linspace(0.0, 2.0, 5)
    rows = [
        _row(t, 1.0 + t, spacing=0.01, cfl=0.4, eos="tait", status="ok"),
        _row(t, 1.2 + t, spacing=0.02, cfl=0.4, eos="tait", status="ok"),
        _row(t, 1.5 + t, spacing=0.01, cfl=0.4, eos="-", solver="dfsph", status="ok"),
        _row(t, 1.9 + t, spacing=0.02, cfl=0.4, eos="-", solver="dfsph", status="ok"),
    ]
    study.add_self_convergence(rows)
    assert [r["reference"] for r in rows] == [True, False, True, False]
    assert [r["self_error"] for r in rows] == pytest.approx([0.0, 0.2, 0.0, 0.4], abs=1e-12)
    # Across solvers, against the WCSPH reference: 0.5 and 0.9.
    assert study.front_difference(rows[2], rows[0]) == pytest.approx(0.5, abs=1e-12)
    assert study.front_difference(rows[3], rows[0]) == pytest.approx(0.9, abs=1e-12)
