"""Device choice and the checks made before any allocation."""
import dataclasses

import pytest
from scenes_for_tests import scene_dict

from streamsim.core.device import Device, find_device, list_devices
from streamsim.core.scene import scene_from_dict
from streamsim.core.simulation import Simulation
from streamsim.errors import DeviceError, SceneError


def test_default_is_pocl_cpu(monkeypatch):
    monkeypatch.delenv("PYOPENCL_CTX", raising=False)
    info, _ = find_device(None)
    assert "portable computing language" in info.platform.lower() and info.kind == "CPU"


def test_selection_by_index_name_and_env(monkeypatch):
    first = list_devices()[0][0]
    assert find_device(first.spec)[0] == first
    assert find_device(first.name[:6].lower())[0] == first
    monkeypatch.setenv("PYOPENCL_CTX", first.spec)
    assert find_device(None)[0] == first


def test_no_match_lists_the_devices():
    with pytest.raises(DeviceError, match=r"no OpenCL device matches '9:9'; devices: \[0:0\]"):
        find_device("9:9")


def test_float64_without_fp64_is_refused(device):
    fake = Device.__new__(Device)
    fake.__dict__.update(device.__dict__)
    fake.info = dataclasses.replace(device.info, fp64=False)
    with pytest.raises(DeviceError, match="no fp64 support"):
        Simulation(scene_from_dict(scene_dict()), precision="float64", device=fake)


def test_more_particles_than_memory_is_refused_before_allocating(device):
    d = scene_dict()
    d["particles"]["count"] = 2 ** 31 - 1      # the largest count: ~100 GiB of host arrays
    # refused by the memory budget, before the initial state is made (streamsim/core/memory.py)
    with pytest.raises(SceneError, match=r"particles.count: 2147483647 particles need about "
                                         r"[0-9.]+ GiB of host memory"):
        Simulation(scene_from_dict(d), device=device)


def test_local_size_beyond_the_device_is_refused(device):
    with pytest.raises(DeviceError, match="local size"):
        Simulation(scene_from_dict(scene_dict()), device=device, local_size=10 ** 6)
