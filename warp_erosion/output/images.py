"""Point-splat renders of a run's frames (``renders/frame_NNNNN.png``), every frame or every
``[render].every``-th, and from the same images an optional contact sheet (one PNG of the frames
side by side, kept up to date as they come) and an animated GIF (written at the end)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .base import atomic_path, atomic_write, check_finite

if TYPE_CHECKING:
    from ..solver import Simulation

__all__ = ["FrameRenderer", "contact_sheet", "rendered_frames"]


def rendered_frames(every: int, first: int, last: int) -> list[int]:
    """The frames from ``first`` to ``last`` (inclusive) that a run with ``[render].every =
    every`` renders: the multiples of ``every`` (so from frame 0, the initial state, on).

    Multiples, not "every N-th after the first frame drawn", so that a resumed run renders the
    same frames as one that ran through."""
    if every < 1:
        raise ValueError(f"every = {every}: expected an integer >= 1")
    return list(range(-(-first // every) * every, last + 1, every))


def contact_sheet(
    tiles: Sequence[np.ndarray], columns: int, labels: Sequence[str] | None = None
) -> np.ndarray:
    """``tiles`` (8-bit RGB images of one size) in a grid of ``columns`` tiles a row, filled row by
    row; fewer tiles than ``columns`` make one row of just those. ``labels`` (one per tile, or
    None) are drawn in each tile's top-left corner. Returns the sheet, 8-bit RGB, of
    ``min(len(tiles), columns)`` tiles across and ``ceil(len(tiles) / columns)`` down; the cells a
    last, short row leaves empty take the first tile's corner colour (the render's background)."""
    if not tiles:
        raise ValueError("a contact sheet needs at least one frame")
    if columns < 1:
        raise ValueError(f"columns = {columns}: expected an integer >= 1")
    height, width = tiles[0].shape[:2]
    if any(t.shape != tiles[0].shape for t in tiles):
        raise ValueError("the tiles of a contact sheet must all have one size")
    across, down = min(len(tiles), columns), math.ceil(len(tiles) / columns)
    sheet = np.empty((down * height, across * width, 3), np.uint8)
    sheet[...] = tiles[0][0, 0, :3]
    for k, tile in enumerate(tiles):
        row, col = divmod(k, columns)
        sheet[row * height : (row + 1) * height, col * width : (col + 1) * width] = tile[..., :3]
    if labels:
        sheet = _draw_labels(sheet, labels, width, height, columns)
    return sheet


def _draw_labels(
    sheet: np.ndarray, labels: Sequence[str], width: int, height: int, columns: int
) -> np.ndarray:
    from PIL import Image, ImageDraw, ImageFont

    image = Image.fromarray(sheet)
    draw = ImageDraw.Draw(image)
    size = max(8, height // 20)  # legible at 360 px high (18 px) without covering the picture
    try:
        font = ImageFont.load_default(size=size)
    except (TypeError, OSError):  # a Pillow without FreeType: the fixed bitmap font
        font = ImageFont.load_default()
    for k, text in enumerate(labels):
        row, col = divmod(k, columns)
        draw.text((col * width + size // 2, row * height + size // 3), text, fill=(200, 200, 200), font=font)
    return np.asarray(image)


class FrameRenderer:
    """Renders frames as point splats (:mod:`warp_erosion.render`) to ``<directory>/*.png``: frame 0
    and every ``[render].every``-th frame (:func:`rendered_frames`). With ``[render].contact_sheet``
    it also writes those frames side by side in one PNG in ``directory`` (:func:`contact_sheet`,
    ``[render].contact_columns`` a row), rewritten after each rendered frame so that a killed run
    leaves a sheet of the frames it finished; given ``animation`` (a ``.gif`` path), all of them as
    one animated GIF at the end.

    The camera, lights and colours come from the scene's ``[render]``. Building one builds the
    splat renderer; :func:`~warp_erosion.output.writers_for` builds one only when ``[render]``
    asks for images, so a scene without image output never compiles a splat kernel.

    With ``resume=True`` the sheet and the animation start from the frame PNGs the interrupted run
    left in ``directory``, so they show the whole run, not only its continuation.
    """

    def __init__(
        self,
        directory: str | Path,
        sim: Simulation,
        *,
        animation: str | Path | None = None,
        resume: bool = False,
    ):
        from ..render import SplatRenderer, frame

        rc = sim.config.render
        self._frame = frame
        self.directory = Path(directory)
        self.resume = resume
        self.every = int(rc.every)
        self.files: list[Path] = []
        self.rendered: list[int] = []
        """The frames drawn so far (with ``resume``, those of the interrupted run found on disk too)."""
        self._kept: list[tuple[int, np.ndarray]] = []  # (frame, 8-bit image) for the sheet and GIF
        self._animation = Path(animation) if animation else None
        # Beside the frames it is made of: the writer owns its folder, so nothing else decides it.
        self._sheet = self.directory / rc.contact_sheet if rc.contact_sheet else None
        self._columns = int(rc.contact_columns)
        self.camera = frame.scene_camera(sim.config)
        self.lights = frame.scene_lights(sim.config)
        self._renderer = SplatRenderer(sim.device)
        self._fps = sim.config.simulation.fps

    @property
    def _keeps_frames(self) -> bool:
        return self._animation is not None or self._sheet is not None

    def start(self, sim: Simulation) -> None:
        if self.resume:
            if self._keeps_frames:
                self._reload(sim.frame)
            return
        self.write(sim)

    def write(self, sim: Simulation) -> Path | None:
        """Render ``sim``'s current frame if it is one of those to render; the PNG written, or
        None for a frame left out."""
        if sim.frame % self.every:
            return None
        state = sim.state.numpy((*self._frame.STATE_FIELDS, "ids"))
        check_finite(sim, state, f"the image of frame {sim.frame}")
        frame = self._frame.render_state(
            sim, state, renderer=self._renderer, camera=self.camera, lights=self.lights
        )
        path = atomic_write(self.directory / f"frame_{sim.frame:05d}.png", lambda f: f.write(frame.to_png()))
        self.files.append(path)
        self.rendered.append(sim.frame)
        if self._keeps_frames:
            self._kept.append((sim.frame, frame.to_uint8()))  # 8-bit: a quarter of the float frame
        if self._sheet is not None:
            self._write_sheet()
        return path

    def _reload(self, frame: int) -> None:
        """The frames up to ``frame`` that the interrupted run rendered, read back from its PNGs
        (lossless: the same 8-bit pixels it drew; one of another size than ours is left out)."""
        from PIL import Image

        size = (self.camera.width, self.camera.height)
        for number in rendered_frames(self.every, 0, frame):
            path = self.directory / f"frame_{number:05d}.png"
            if path.is_file():
                with Image.open(path) as im:
                    if im.size == size:
                        self._kept.append((number, np.asarray(im.convert("RGB"))))
                        self.rendered.append(number)

    def _label(self, frame: int) -> str:
        return f"t = {frame / self._fps:.2f} s"

    def _write_sheet(self) -> None:
        sheet = contact_sheet(
            [image for _, image in self._kept], self._columns, [self._label(f) for f, _ in self._kept]
        )
        from ..render import save_png

        with atomic_path(self._sheet) as tmp:
            save_png(tmp, sheet)
        if self._sheet not in self.files:
            self.files.append(self._sheet)

    def describe(self) -> str:
        """One line for the run's summary: which frames became images, and the sheet or GIF."""
        shown = self.rendered
        if not shown:
            what = "no frame rendered"
        elif len(shown) <= 8:
            what = f"frames {', '.join(map(str, shown))}"
        else:
            what = f"{len(shown)} frames ({shown[0]}, {shown[1]}, … {shown[-1]})"
        extra = []
        if self._sheet is not None and self._sheet in self.files:
            extra.append(f"contact sheet {self.directory.name}/{self._sheet.name}")
        if self._animation is not None and self._animation in self.files:
            extra.append(f"animation {self._animation.name}")
        return f"{self.directory.name}/: {what} rendered" + (f"; {', '.join(extra)}" if extra else "")

    def close(self) -> None:
        if self._animation is not None and self._kept:
            from ..render import save_animation

            # One GIF frame per rendered frame, shown for as long as the frames it stands for.
            save_animation(self._animation, [image for _, image in self._kept], fps=self._fps / self.every)
            self.files.append(self._animation)
            self._kept = []  # close() may be called again; the sheet is written already
