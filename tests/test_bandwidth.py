"""The triad kernel and the bandwidth measurements (values and result keys; never timings)."""
import numpy as np
import pyopencl as cl
import pytest

from streamsim.bench.bandwidth import (
    TRIAD_WIDTHS,
    measure_numpy_triad,
    measure_triad,
    measure_triads,
    summarize,
)
from streamsim.core.build import build_pass

KEYS = {"gbps_median", "gbps_spread", "gbps_p25", "gbps_p75", "gbps_min", "gbps_max",
        "gbps_samples", "seconds_median", "bytes_per_array", "elements", "bytes_counted",
        "repeats", "warmup", "launches_per_repeat", "backend", "precision"}


@pytest.mark.parametrize("precision", ["float32", "float64"])
@pytest.mark.parametrize("width", TRIAD_WIDTHS)
def test_triad_kernel_matches_numpy(device, cl_ctx, queue, precision, width):
    if precision == "float64" and not device.info.fp64:
        pytest.skip("no fp64")
    dtype = np.float32 if precision == "float32" else np.float64
    rng = np.random.default_rng(7)
    n = 1024 + 3 * 16                                  # a multiple of every width, not of 1024
    b, c = rng.normal(size=n).astype(dtype), rng.normal(size=n).astype(dtype)
    s = dtype(1.7)
    mf = cl.mem_flags
    a_buf = cl.Buffer(cl_ctx, mf.READ_WRITE, b.nbytes)
    b_buf = cl.Buffer(cl_ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=b)
    c_buf = cl.Buffer(cl_ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=c)
    kernel = build_pass(cl_ctx, "triad", {"WIDTH": width}, precision)
    vectors = n // width
    kernel(queue, (((vectors + 63) // 64) * 64,), (64,), np.uint32(vectors), a_buf, b_buf,
           c_buf, s)
    a = np.empty_like(b)
    cl.enqueue_copy(queue, a, a_buf)
    queue.finish()
    # FP_CONTRACT is off: one rounded multiply, one rounded add, as numpy does.
    np.testing.assert_array_equal(a, b + s * c)


def test_measure_triad_reports_every_key(device):
    r = measure_triad(device, 1 << 16, repeats=3, warmup=1, min_seconds=1e-3)
    assert KEYS | {"width", "local_size", "build_seconds", "device"} <= set(r)
    assert r["backend"] == "opencl" and r["repeats"] == len(r["gbps_samples"]) == 3
    assert r["bytes_counted"] == 3 * r["bytes_per_array"]      # STREAM counts 3 arrays
    assert r["elements"] % r["width"] == 0 and r["bytes_per_array"] <= 1 << 16
    assert 0 < r["gbps_min"] <= r["gbps_median"] <= r["gbps_max"]
    assert r["gbps_spread"] >= 0 and r["launches_per_repeat"] >= 1


def test_measure_numpy_triad_and_interleaved(device):
    r = measure_numpy_triad(1 << 16, repeats=3, warmup=1, min_seconds=1e-3)
    assert KEYS <= set(r) and r["backend"] == "numpy"
    both = measure_triads(device, 1 << 16, repeats=3, warmup=1, min_seconds=1e-3)
    assert both["opencl"]["bytes_per_array"] == both["numpy"]["bytes_per_array"]
    assert both["ratio_median"] > 0


def test_summarize():
    s = summarize([1.0, 2.0, 3.0, 4.0, 100.0])
    assert s["gbps_median"] == 3.0 and s["gbps_p25"] == 2.0 and s["gbps_p75"] == 4.0
    assert s["gbps_spread"] == 2.0 and s["gbps_max"] == 100.0
