"""Shared fixtures: every device-dependent test runs on "cpu" and, when present, "cuda:0"."""

import os

import pytest
import warp as wp

wp.config.log_level = wp.LOG_WARNING
wp.init()

DEVICES = ["cpu"] + (["cuda:0"] if wp.is_cuda_available() else [])
if os.environ.get("WARP_EROSION_TEST_DEVICES"):
    DEVICES = os.environ["WARP_EROSION_TEST_DEVICES"].split(",")


@pytest.fixture(params=DEVICES)
def device(request) -> str:
    """A Warp device name: "cpu", and "cuda:0" where a CUDA device is present."""
    return request.param
