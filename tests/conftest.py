"""Shared fixtures: one OpenCL device for the whole session.

Tests run on the default device (PoCL CPU) unless PYOPENCL_CTX or
STREAMSIM_DEVICE names another, so the same suite checks a GPU by selection.
"""
import os

import pytest

from streamsim.device import get_device


@pytest.fixture(scope="session")
def device():
    return get_device(os.environ.get("STREAMSIM_DEVICE"))


@pytest.fixture(scope="session")
def cl_ctx(device):
    return device.context


@pytest.fixture(scope="session")
def queue(device):
    return device.queue
