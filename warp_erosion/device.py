"""The device string of every face (API, CLI, bench, study) parsed in one place."""

from __future__ import annotations

import warp as wp

from .errors import InputError

__all__ = ["DeviceError", "resolve_device"]


class DeviceError(InputError):
    """A device string that names no usable device (the faces report it in one line, exit 2)."""


def resolve_device(device: str | None) -> str:
    """``"auto"``/None → ``"cuda"`` when a CUDA device is present, else ``"cpu"``; ``"cpu"``,
    ``"cuda"`` and ``"cuda:N"`` are checked against the devices present."""
    if device in (None, "auto"):
        return "cuda" if wp.is_cuda_available() else "cpu"
    if not isinstance(device, str):
        raise DeviceError(f"device {device!r}: expected cpu, cuda, cuda:N or auto")
    if device == "cpu":
        return device
    if device == "cuda" or device.startswith("cuda:"):
        if not wp.is_cuda_available():
            raise DeviceError(f"device {device!r}: no CUDA device is available here; use cpu or auto")
        if device != "cuda":
            index = device[5:]
            if not index.isdigit() or int(index) >= wp.get_cuda_device_count():
                raise DeviceError(
                    f"device {device!r}: expected cuda:N with N < {wp.get_cuda_device_count()} "
                    "(the CUDA devices present)"
                )
        return device
    raise DeviceError(f"device {device!r}: expected cpu, cuda, cuda:N or auto")
