"""Choosing the OpenCL device.

Default: the PoCL CPU device (from ``pocl-binary-distribution``). Otherwise the
same convention as pyopencl's ``create_some_context``: ``PYOPENCL_CTX`` or an
explicit spec ``"P"`` / ``"P:D"`` (platform and device indices) or a
case-insensitive substring of "platform name / device name".
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import pyopencl as cl

from streamsim.errors import DeviceError


@dataclass(frozen=True)
class DeviceInfo:
    platform_index: int
    device_index: int
    platform: str
    name: str
    kind: str
    fp64: bool
    global_mem: int
    max_alloc: int
    compute_units: int

    @property
    def spec(self) -> str:
        return f"{self.platform_index}:{self.device_index}"

    def describe(self) -> str:
        gib = self.global_mem / 2**30
        return (f"[{self.spec}] {self.platform} / {self.name} ({self.kind}, "
                f"{self.compute_units} CUs, {gib:.1f} GiB, fp64={'yes' if self.fp64 else 'no'})")


def _kind(device) -> str:
    t = device.type
    if t & cl.device_type.GPU:
        return "GPU"
    if t & cl.device_type.CPU:
        return "CPU"
    if t & cl.device_type.ACCELERATOR:
        return "accelerator"
    return "other"


def list_devices() -> list[tuple[DeviceInfo, cl.Device]]:
    """Every OpenCL device on every platform, with its facts."""
    found = []
    try:
        platforms = cl.get_platforms()
    except cl.Error:
        platforms = []
    for pi, platform in enumerate(platforms):
        try:
            devices = platform.get_devices()
        except cl.Error:
            continue
        for di, d in enumerate(devices):
            info = DeviceInfo(
                platform_index=pi, device_index=di,
                platform=platform.name.strip(), name=d.name.strip(), kind=_kind(d),
                fp64=bool(d.double_fp_config), global_mem=d.global_mem_size,
                max_alloc=d.max_mem_alloc_size, compute_units=d.max_compute_units)
            found.append((info, d))
    return found


def _no_match(spec: str, devices) -> DeviceError:
    lines = "; ".join(info.describe() for info, _ in devices) or "none: no OpenCL platform found"
    return DeviceError(f"no OpenCL device matches {spec!r}; devices: {lines}")


def find_device(spec: str | None = None) -> tuple[DeviceInfo, cl.Device]:
    """Resolve a device spec (see module docstring); None means PYOPENCL_CTX or PoCL CPU."""
    devices = list_devices()
    if spec is None:
        spec = os.environ.get("PYOPENCL_CTX") or None
    if spec is None:
        for info, d in devices:
            if "portable computing language" in info.platform.lower() and info.kind == "CPU":
                return info, d
        if devices:
            return devices[0]
        raise _no_match("default (PoCL CPU)", devices)
    spec = spec.strip()
    parts = spec.split(":")
    if all(p.isdigit() for p in parts if p) and 1 <= len(parts) <= 2 and parts[0]:
        pi = int(parts[0])
        di = int(parts[1]) if len(parts) == 2 and parts[1] else 0
        for info, d in devices:
            if info.platform_index == pi and info.device_index == di:
                return info, d
        raise _no_match(spec, devices)
    needle = spec.lower()
    for info, d in devices:
        if needle in f"{info.platform} / {info.name}".lower():
            return info, d
    raise _no_match(spec, devices)


class Device:
    """An OpenCL context and in-order queue on one device."""

    def __init__(self, spec: str | None = None, profiling: bool = False):
        self.info, self.cl_device = find_device(spec)
        self.context = cl.Context([self.cl_device])
        props = cl.command_queue_properties.PROFILING_ENABLE if profiling else 0
        self.queue = cl.CommandQueue(self.context, properties=props)

    def check_precision(self, precision: str) -> None:
        if precision == "float64" and not self.info.fp64:
            raise DeviceError(f"device {self.info.name!r} has no fp64 support; use --precision float32")

    @property
    def is_cpu(self) -> bool:
        """A CPU device (PoCL): its buffers live in the host's memory."""
        return bool(self.cl_device.type & cl.device_type.CPU)

    def check_memory(self, nbytes_total: int, largest_buffer: int) -> None:
        """Refuse before allocating when the state cannot fit (checked, not attempted)."""
        if largest_buffer > self.info.max_alloc or nbytes_total > self.info.global_mem:
            raise DeviceError(
                f"state needs {nbytes_total / 2**20:.1f} MiB (largest buffer "
                f"{largest_buffer / 2**20:.1f} MiB) but device {self.info.name!r} has "
                f"{self.info.global_mem / 2**20:.0f} MiB (max buffer {self.info.max_alloc / 2**20:.0f} MiB)")


_DEFAULT: dict[str | None, Device] = {}


def get_device(spec: str | None = None) -> Device:
    """One Device per spec per process (contexts are costly to make)."""
    key = spec if spec is not None else os.environ.get("PYOPENCL_CTX")
    if key not in _DEFAULT:
        _DEFAULT[key] = Device(spec)
    return _DEFAULT[key]
