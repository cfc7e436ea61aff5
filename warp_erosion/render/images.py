"""Rendered frames as images: 8-bit conversion, PNG (files and notebook display), GIF and MP4."""

from __future__ import annotations

import io
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import warp as wp


def to_uint8(image: Any) -> np.ndarray:
    if isinstance(image, Image):
        image = image.pixels
    elif isinstance(image, wp.array):
        image = image.numpy()
    arr = np.asarray(image)
    if arr.dtype != np.uint8:
        arr = (np.clip(np.nan_to_num(arr.astype(np.float32)), 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
    if arr.ndim not in (2, 3) or (arr.ndim == 3 and arr.shape[2] not in (3, 4)):
        raise ValueError(f"an image must have shape (H, W), (H, W, 3) or (H, W, 4), got {arr.shape}")
    return arr


@dataclass
class Image:
    """A rendered frame that shows itself in a notebook (``_repr_png_``) and saves as PNG."""

    pixels: np.ndarray = field(repr=False)
    """Linear RGB in [0, 1], shape (H, W, 3) float32 (or uint8)."""

    @property
    def width(self) -> int:
        return int(self.pixels.shape[1])

    @property
    def height(self) -> int:
        return int(self.pixels.shape[0])

    def to_uint8(self) -> np.ndarray:
        """8-bit RGB, shape (H, W, 3)."""
        return to_uint8(self.pixels)

    def to_png(self) -> bytes:
        """The frame encoded as PNG."""
        from PIL import Image as _PILImage

        buffer = io.BytesIO()
        _PILImage.fromarray(self.to_uint8()).save(buffer, format="PNG")
        return buffer.getvalue()

    def _repr_png_(self) -> bytes:
        return self.to_png()

    def save(self, path: str | Path) -> Path:
        """Write the frame as PNG; returns the path."""
        return save_png(path, self.pixels)

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        return np.asarray(self.pixels, dtype=dtype)

    def __repr__(self) -> str:
        return f"Image({self.width}×{self.height})"


def save_png(path: str | Path, image: Any) -> Path:
    """Write an image (float in [0, 1] or uint8; (H, W), (H, W, 3) or (H, W, 4)) as PNG via Pillow."""
    from PIL import Image as _PILImage

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _PILImage.fromarray(to_uint8(image)).save(path, format="PNG")
    return path


def save_animation(path: str | Path, frames: Iterable[Any], fps: float = 24.0) -> Path:
    """Write frames as an animated GIF (Pillow) or, when imageio is installed, an MP4.

    The format follows the suffix: ``.gif`` always works; ``.mp4`` needs ``imageio`` with an ffmpeg
    plugin (not a dependency of warp_erosion).
    """
    path = Path(path)
    images = [to_uint8(frame) for frame in frames]
    if not images:
        raise ValueError("save_animation needs at least one frame")
    path.parent.mkdir(parents=True, exist_ok=True)
    suffix = path.suffix.lower()
    if suffix == ".gif":
        from PIL import Image as _PILImage

        pil = [_PILImage.fromarray(img) for img in images]
        pil[0].save(path, save_all=True, append_images=pil[1:], duration=max(1, round(1000.0 / fps)), loop=0)
    elif suffix == ".mp4":
        try:
            import imageio.v2 as imageio
        except ImportError as err:
            raise RuntimeError(
                f"writing {path.name} needs imageio with ffmpeg (pip install imageio[ffmpeg]); "
                "or save a .gif, which needs only Pillow"
            ) from err
        imageio.mimwrite(path, images, fps=fps)
    else:
        raise ValueError(f"save_animation writes .gif or .mp4, got {path.name!r}")
    return path
