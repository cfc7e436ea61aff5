"""Synthetic particle frames and USD's own validators, shared by the USD cache tests.

:data:`FRAME_SOURCE` is source text, not only a function, because test_usd.py also runs it in
the child processes it kills mid-write: both sides then make the very same frames, and what a
killed writer left on disk can be compared array by array. tests/ is on sys.path as
sph_harness.py is.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
from pxr import Gf, Usd, UsdUtils

from warp_erosion.output import UsdCacheWriter

try:
    from pxr import UsdValidation
except ImportError:  # usd-core before 24.11
    UsdValidation = None

# Deterministic frames shared by this process and the subprocesses that get killed.
FRAME_SOURCE = textwrap.dedent(
    """
    import numpy as np

    def make_frame(frame, count=60):
        rng = np.random.default_rng(frame)
        fluid = min(count, 10 + 5 * frame)  # erosion: solids become fluid, ids keep their particle
        ids = np.arange(count, dtype=np.int64) * 3 + 1000
        positions = (rng.random((count, 3)) + frame).astype(np.float32)
        velocities = rng.standard_normal((count, 3)).astype(np.float32)
        return {
            "fluid": {"positions": positions[:fluid], "velocities": velocities[:fluid],
                      "ids": ids[:fluid], "widths": 0.02},
            "solid": {"positions": positions[fluid:], "velocities": velocities[fluid:],
                      "ids": ids[fluid:], "widths": np.full(count - fluid, 0.03, np.float32)},
        }
    """
)
_namespace: dict = {}
exec(FRAME_SOURCE, _namespace)
make_frame = _namespace["make_frame"]


def assert_frame_equal(read: dict, written: dict) -> None:
    """The groups read back hold exactly the arrays written; a scalar width reads back per point."""
    assert sorted(read) == sorted(written)
    for group, fields in written.items():
        for key in ("positions", "velocities", "ids"):
            np.testing.assert_array_equal(read[group][key], np.asarray(fields[key]))
        np.testing.assert_array_equal(
            read[group]["widths"],
            np.broadcast_to(np.float32(fields["widths"]), (len(fields["ids"]),)),
        )


def validation_problems(path: Path) -> list[str]:
    """Errors and warnings of USD's checkers: ComplianceChecker where the installed USD still has it,
    and UsdValidation (all registered validators, over every time code), which replaced it."""
    problems = []
    if hasattr(UsdUtils, "ComplianceChecker"):
        checker = UsdUtils.ComplianceChecker(rootPackageOnly=False, skipVariants=False, verbose=False)
        checker.CheckCompliance(str(path))
        problems += [f"ComplianceChecker: {m}" for m in checker.GetErrors() + checker.GetFailedChecks()]
    if UsdValidation is not None:
        stage = Usd.Stage.Open(str(path))
        validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
        assert len(validators) > 10
        context = UsdValidation.ValidationContext(validators)
        times = UsdValidation.ValidationTimeRange(
            Gf.Interval(stage.GetStartTimeCode(), stage.GetEndTimeCode()), True
        )
        for error in context.Validate(stage, times):
            if error.GetType() != UsdValidation.ValidationErrorType.Info:
                problems.append(f"UsdValidation: {error.GetErrorAsString()}")
    return problems


def write_cache(path: Path, frames: int, **kwargs) -> list[dict]:
    """A cache of ``frames`` frames of :func:`make_frame` at 24 fps; returns what was written."""
    written = []
    with UsdCacheWriter(path, fps=24, **kwargs) as writer:
        for frame in range(frames):
            written.append(make_frame(frame))
            writer.write_frame(frame, written[-1])
    return written
