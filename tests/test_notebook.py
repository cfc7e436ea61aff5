"""docs/notebooks/quickstart.ipynb is a real notebook: stored without outputs, and executed here top
to bottom in a Jupyter kernel (nbclient), with its images rendered inline."""

from __future__ import annotations

import base64
import io
import os
import sys
import time
from pathlib import Path

import nbclient
import nbformat
from PIL import Image as PilImage

NOTEBOOK = Path(__file__).resolve().parent.parent / "docs" / "notebooks" / "quickstart.ipynb"


def _outputs(cell, kind: str) -> list:
    return [o for o in cell.get("outputs", []) if o.get("output_type") == kind]


def test_notebook_is_stored_valid_and_without_outputs():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert len(code) >= 4
    assert all(c.outputs == [] and c.execution_count is None for c in code), (
        "strip the outputs before committing"
    )


def test_notebook_runs_top_to_bottom_with_its_images_inline(tmp_path, monkeypatch):
    # The kernel spec launches "python" from PATH: make it this interpreter (the one with the package).
    monkeypatch.setenv("PATH", f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    client = nbclient.NotebookClient(
        nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    )
    start = time.perf_counter()
    client.execute()  # raises CellExecutionError, with the cell and its traceback, if a cell fails
    elapsed = time.perf_counter() - start
    assert elapsed < 120, f"the notebook took {elapsed:.0f} s; keep it under a minute"

    code = [c for c in nb.cells if c.cell_type == "code"]
    assert not any(_outputs(c, "error") for c in code)
    images = []
    for cell in code:
        for out in _outputs(cell, "execute_result") + _outputs(cell, "display_data"):
            if "image/png" in out["data"]:
                images.append(base64.b64decode(out["data"]["image/png"]))
    assert len(images) == 2, "the start and the splash, each shown inline"
    for png in images:
        assert png[:8] == b"\x89PNG\r\n\x1a\n"
        assert PilImage.open(io.BytesIO(png)).size == (480, 360)
    assert images[0] != images[1]  # the drop moved

    printed = "".join(o["text"] for c in code for o in _outputs(c, "stream") if o["name"] == "stdout")
    assert "t = 0.333 s" in printed and "dt set by the" in printed
    assert list(tmp_path.iterdir()) == []  # a notebook that writes nothing
