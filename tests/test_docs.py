"""The docs stay true: every code sample runs as written, the scene reference is generated, the
example runs, every name is listed."""

from __future__ import annotations

import dataclasses
import json
import os
import re
import runpy
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest

import warp_erosion
from warp_erosion import docs
from warp_erosion.config import load_scene_config
from warp_erosion.scene import Scene

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
PAGES = [ROOT / "README.md", *sorted(DOCS.glob("*.md"))]

_FENCE = re.compile(r"^```(\w*)[ \t]*\n(.*?)^```[ \t]*$", re.M | re.S)
SETUP_PREFIX = "pip install"
"""Shell lines that set the checkout up (README's first block, quickstart's Install): not run."""


def code_samples(text: str, page: str = "page") -> list[dict]:
    """The fenced ```python and ```bash blocks of a Markdown page, in page order, as
    ``{"lang", "code", "where"}`` (``where`` = "page:line" of the block's first line). A bash
    block becomes one sample per command line; blank lines, comment lines and the set-up lines
    (:data:`SETUP_PREFIX`) are left out."""
    samples = []
    for m in _FENCE.finditer(text):
        lang, body = m.group(1), m.group(2)
        first = text.count("\n", 0, m.start()) + 2  # 1-based line of the block's first code line
        if lang == "python":
            samples.append({"lang": "python", "code": body, "where": f"{page}:{first}"})
        elif lang == "bash":
            for k, line in enumerate(body.splitlines()):
                command = line.strip()
                if command and not command.startswith("#") and not command.startswith(SETUP_PREFIX):
                    samples.append({"lang": "bash", "code": command, "where": f"{page}:{first + k}"})
    return samples


# Runs a page's samples in one fresh interpreter, as a reader pasting them in order would: the
# python blocks share one namespace, each shell line runs in bash in the same folder.
_RUNNER = """
import json, subprocess, sys, time
ns = {"__name__": "__main__"}
for sample in json.load(open(sys.argv[1], encoding="utf-8")):
    start = time.perf_counter()
    if sample["lang"] == "python":
        exec(compile(sample["code"], sample["where"], "exec"), ns)
    elif subprocess.run(["bash", "-c", sample["code"]]).returncode != 0:
        sys.exit(f"{sample['where']}: `{sample['code']}` failed")
    print(f"sample took {time.perf_counter() - start:6.1f} s: {sample['where']}", file=sys.stderr, flush=True)
"""


def test_scene_reference_is_up_to_date():
    proc = subprocess.run(
        [sys.executable, "-m", "warp_erosion.docs", "--check"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr + "\n(regenerate: python -m warp_erosion.docs)"


def test_check_fails_on_a_stale_or_missing_reference(tmp_path, capsys):
    stale = tmp_path / "scene_reference.md"
    stale.write_text(docs.generate_scene_reference().replace("Rest density", "Rest dens"), encoding="utf-8")
    assert docs.main(["--check", "--output", str(stale)]) == 1
    assert docs.main(["--check", "--output", str(tmp_path / "missing.md")]) == 1
    assert "python -m warp_erosion.docs" in capsys.readouterr().err
    assert docs.main(["--output", str(stale)]) == 0
    assert docs.main(["--check", "--output", str(stale)]) == 0


def test_reference_lists_every_key_of_every_table_with_its_metadata():
    text = docs.generate_scene_reference()
    tables = docs.collect_tables()
    assert {t.header for t in tables} >= {
        "[simulation]",
        "[domain]",
        "[fluid]",
        "[[fluid.block]]",
        "[[solid]]",
        "[output]",
        "[render]",
    }
    for table in tables:
        section = text.split(f"## `{table.header}`" if table.path else "## Top level")[1].split("\n## ")[0]
        for f in dataclasses.fields(table.cls):
            row = next((r for r in section.splitlines() if r.startswith(f"| `{f.name}` |")), None)
            assert row is not None, f"{table.header}.{f.name} missing from the reference"
            meta = f.metadata
            if meta.get("unit"):
                assert f"| {meta['unit']} |" in row
            for limit, sign in (("gt", ">"), ("ge", "≥"), ("le", "≤")):
                if meta.get(limit) is not None:
                    assert f"{sign} {meta[limit]}" in row, (f.name, row)
            assert meta["doc"].split()[0].replace("|", "\\|") in row


def test_reference_renders_types_choices_and_defaults():
    rows = {
        line.split(" | ")[0][3:-1]: line
        for line in docs.generate_scene_reference().splitlines()
        if line.startswith("| `")
    }
    assert '`"tait"`, `"ideal_gas"`' in rows["eos"]
    assert 'number or "auto"' in rows["time_step"] and '`"auto"`; > 0' in rows["time_step"]
    assert "| [x, y, z] | `[0.0, -9.81, 0.0]` | m/s² |" in rows["gravity"]
    assert "[x, y, z], optional | none" in rows["center"]
    assert "number or [x, y, z]" in rows["scale"]
    assert "array of tables `[[fluid.block]]`" in rows["block"]
    assert "| boolean | `true` |" in rows["clamp_negative_pressure"]
    assert "\\|n\\|·h" in rows["surface_threshold"]  # pipes in a doc do not split the table


def test_reference_example_scene_is_valid():
    text = docs.generate_scene_reference()
    example = re.search(r"```toml\n(.*?)```", text, re.S).group(1)
    scene = Scene(load_scene_config(tomllib.loads(example)), device="cpu")
    assert scene.fluid_particle_count > 0 and scene.solid_particle_count > 0


def test_api_page_lists_every_public_name():
    text = (DOCS / "api.md").read_text(encoding="utf-8")
    listed = set(re.findall(r"^\| `([A-Za-z_][A-Za-z0-9_]*)", text, re.M))
    assert listed == set(warp_erosion.__all__), (
        f"missing: {sorted(set(warp_erosion.__all__) - listed)}; "
        f"not public: {sorted(listed - set(warp_erosion.__all__))}"
    )


def test_quickstart_documents_every_cli_flag():
    from warp_erosion.run import _parser

    text = (DOCS / "quickstart.md").read_text(encoding="utf-8")
    flags = {s for a in _parser()._actions for s in a.option_strings if s.startswith("--") and s != "--help"}
    assert flags >= {"--device", "--frames", "--output", "--plan", "--strict", "--quiet", "--verbose"}
    for flag in flags:
        assert f"`{flag}" in text, flag


@pytest.mark.parametrize("page", ["quickstart.md", "physics.md", "api.md", "scene_reference.md"])
def test_relative_links_point_at_files(page):
    # accuracy.md, stability.md and performance.md are written by other reports; a link to them
    # must at least stay inside docs/.
    text = (DOCS / page).read_text(encoding="utf-8")
    for target in re.findall(r"\]\((?!https?://|#)([^)#]+)", text):
        path = (DOCS / target).resolve()
        if path.name in ("accuracy.md", "stability.md", "performance.md"):
            assert path.parent == DOCS.resolve(), target
        else:
            assert path.exists(), f"{page} links to {target}, which does not exist"


def test_example_notebook_runs_and_writes_its_outputs(tmp_path, monkeypatch):
    out = tmp_path / "out"
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("WARP_EROSION_EXAMPLE_OUT", str(out))
    start = time.perf_counter()
    ns = runpy.run_path(str(DOCS / "example_notebook.py"), run_name="__main__")
    elapsed = time.perf_counter() - start
    assert elapsed < 60, f"the example took {elapsed:.1f} s; keep it under ~20 s"

    png = out / "frame.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert ns["image"].width == 320 and ns["image"].height == 240
    assert ns["image"]._repr_png_()[:4] == b"\x89PNG"  # shows itself in a notebook

    frames = ns["frames"]  # read back from the USD cache
    assert sorted(frames) == list(range(ns["config"].simulation.frames + 1))
    assert (out / "notebook_splash.usdc").is_file()
    assert set(frames[0]) == {"fluid", "solid"}

    budget, budget_0 = ns["budget"], ns["budget_0"]
    assert budget.total == pytest.approx(budget_0.total, rel=1e-9)
    assert budget.intact < budget_0.intact  # the pebble eroded
    assert len(ns["x"]) == len(ns["rho"]) == len(frames[max(frames)]["fluid"]["positions"])
    assert not list(tmp_path.glob("*.npz")) and sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_code_samples_are_found_and_set_up_lines_left_out():
    readme = code_samples((ROOT / "README.md").read_text(encoding="utf-8"), "README.md")
    assert not any(s["code"].startswith(SETUP_PREFIX) for s in readme)
    assert [s["lang"] for s in readme] == ["bash", "bash", "python"]  # the set-up block runs nothing
    assert readme[0]["code"].startswith("python -m warp_erosion.run scenes/dam_break.toml")
    text = "intro\n\n```bash\npip install -e .\n\n# a note\npython -m x  # y\n```\n\n```text\n$ no\n```\n"
    assert code_samples(text, "p.md") == [{"lang": "bash", "code": "python -m x  # y", "where": "p.md:7"}]
    quickstart = code_samples((DOCS / "quickstart.md").read_text(encoding="utf-8"))
    assert sum(s["lang"] == "python" for s in quickstart) >= 3
    assert "python -m warp_erosion.run" in [s["code"].split("  ")[0].strip() for s in quickstart]


@pytest.mark.parametrize(
    "page",
    [p for p in PAGES if code_samples(p.read_text(encoding="utf-8"))],
    ids=lambda p: p.relative_to(ROOT).as_posix(),
)
def test_every_code_sample_of_the_page_runs_as_written_in_order(page, tmp_path):
    # A fresh folder standing for the checkout: the pages' commands name scenes/*.toml by path,
    # and write their out/ and output/ folders here, not into the repository.
    (tmp_path / "scenes").symlink_to(ROOT / "scenes", target_is_directory=True)
    samples = code_samples(page.read_text(encoding="utf-8"), page.relative_to(ROOT).as_posix())
    (tmp_path / ".samples.json").write_text(json.dumps(samples), encoding="utf-8")
    env = os.environ | {"PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}
    env.pop("WARP_EROSION_EXAMPLE_OUT", None)
    start = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-c", _RUNNER, ".samples.json"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    elapsed = time.perf_counter() - start
    timings = "\n".join(line for line in proc.stderr.splitlines() if line.startswith("sample took"))
    print(f"{page.name}: {elapsed:.1f} s\n{timings}")
    assert proc.returncode == 0, f"{page.name}: a sample failed\n{proc.stdout[-3000:]}\n{proc.stderr[-6000:]}"
