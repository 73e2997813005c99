"""One memory budget, host and device, before any allocation: counts that cannot fit are
refused with the figure and the limit (exit 2), under an address-space limit too, on
either backend and for every family, before the initial state is made."""
import resource
import subprocess
import sys

import pytest

LIMIT = 3 * 2**30          # ulimit -v for the child: the test machine is never at risk


def limited_run(args, timeout=120):
    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (LIMIT, LIMIT))
    return subprocess.run([sys.executable, "-m", "streamsim.cli", *args], preexec_fn=limit,
                          capture_output=True, text=True, timeout=timeout)


def scene_with(tmp_path, text):
    path = tmp_path / "s.toml"
    path.write_text(text)
    return str(path)


BOX = """description = "memory"
[particles]
count = {count}
[time]
dt = 0.01
steps = 2
"""
PLUMMER = """description = "memory"
integrator = "leapfrog"
[particles]
count = {count}
[time]
dt = 0.001
steps = 2
[nbody]
[generator]
type = "plummer"
"""
MORPH = """description = "memory"
[particles]
count = {count}
[time]
dt = 0.01
steps = 2
[kinematic]
type = "morph"
"""
SPH = """description = "memory"
[sph]
dx = 2e-5
"""


@pytest.mark.parametrize("text,count,backend,key", [
    (BOX, 10**9, "numpy", "particles.count"),
    (BOX, 2 * 10**8, "opencl", "particles.count"),
    (PLUMMER, 3 * 10**8, "opencl", "particles.count"),
    (MORPH, 30000**2, "opencl", "particles.count"),
    (SPH, 0, "opencl", "sph.dx"),
])
def test_refused_under_ulimit_before_allocating(tmp_path, text, count, backend, key):
    proc = limited_run(["run", scene_with(tmp_path, text.format(count=count)), "--backend",
                        backend, "--out", str(tmp_path / "o"), "--quiet"])
    err = proc.stderr.strip()
    assert proc.returncode == 2, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert key in err and "GiB of host memory" in err, err
    assert "address-space limit" in err or "available memory" in err, err
    assert not (tmp_path / "o").exists()            # refused before the folder was made


def test_npz_header_claiming_terabytes_is_refused_before_reading(tmp_path):
    import io
    import zipfile

    import numpy as np
    with zipfile.ZipFile(tmp_path / "p.npz", "w") as z:
        for name in ("position", "velocity"):
            head = io.BytesIO()
            np.lib.format.write_array_header_1_0(
                head, {"descr": "<f8", "fortran_order": False, "shape": (10**11, 3)})
            z.writestr(f"{name}.npy", b"\x93NUMPY\x01\x00" + head.getvalue()[8:])
    scene = BOX.format(count=1).replace("count = 1", 'layout = "file"\nfile = "p.npz"')
    proc = limited_run(["run", scene_with(tmp_path, scene), "--out", str(tmp_path / "o")])
    assert proc.returncode == 2 and "particles.file" in proc.stderr, proc.stderr
    assert "GiB of host memory" in proc.stderr
