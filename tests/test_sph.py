"""Weakly compressible SPH: kernel, density summation, reference agreement, physics.

Tolerances, and why:
- float64 device vs numpy reference: the two sum the same terms in different
  orders; relative norms ~1e-15 per sum, amplified by the pressure-gradient
  cancellation (p/rho^2 terms ~ c0^2/rho0 sum to g: ~1e3), so 1e-10 after a few
  steps is loose and still 5 orders under any real discrepancy.
- float32 vs reference: 6e-8 per rounding times the same ~1e3 cancellation: 1e-3.
- partition of unity: Wendland C2 on a lattice is a quadrature of a unit integral;
  its error at h/dx = 1.3 is 1.05 % in 2D, 0.95 % in 3D (computed in float64 below
  as the independent expectation), shrinking with h/dx.
- hydrostatics: the discrete SPH gradient of a linear field on a lattice is
  M = 0.974 of the true one at h/dx = 1.3 (2D), so a settled column carries
  p = rho g h / M, a +2.7 % bias; +0.3 % at h/dx = 1.5. Tolerances 4.5 % / 1.5 %
  of rho0 g H.
"""
import math
import re
import tomllib

import numpy as np
import pyopencl as cl
import pytest

from streamsim.errors import NumericalError, SceneError
from streamsim.families.sph import SPHConfig, SPHSimulation, write_surge_front
from streamsim.families.sph.config import SIGMA, TABLE, SPHParameters
from streamsim.families.sph.reference import SPHReference
from streamsim.families.sph.surge import MARTIN_MOYCE, dimensionless
from streamsim.resources import HEADER_FILES, SCENE_DIR

A = 0.05715   # Martin & Moyce column width


def rel(got, want):
    want = np.asarray(want, dtype=np.float64)
    den = np.linalg.norm(want)
    assert den > 0, "vacuous comparison"
    return np.linalg.norm(np.asarray(got, dtype=np.float64) - want) / den


def dambreak(res=10, **kw):
    return SPHConfig(dx=A / res, **kw)


def tank(res=16, **kw):
    kw.setdefault("alpha", 0.5)
    return SPHConfig(kind="tank", dx=A / res, fluid_size=(A, A, A), tank_size=(A, 1.5 * A, A), **kw)


def reference_of(sim):
    s = sim.state()
    return SPHReference(sim.params, s["position"], s["velocity"], s["density"], sim.n_fluid,
                        euler_every=sim.config.verlet_euler_every,
                        velocity_prev=s["velocity_prev"], density_prev=s["density_prev"],
                        steps=sim.steps, dt=sim.dt, time=sim.time)


# --- the kernel and the parameter table ---------------------------------------------------
def test_parameter_table_matches_sph_h():
    text = HEADER_FILES["sph.h"].read_text()
    idx = {name.lower(): int(i) for name, i in re.findall(r"#define SPH_(\w+)\s+P\[(\d+)\]", text)}
    names = {"support2": "support2", "w0": "w0", "gradf": "gradf", "b": "B"}
    order = sorted(idx, key=idx.get)
    assert [names.get(k, k) for k in order] == list(TABLE)
    assert f"#define SPH_NPARAMS  {len(TABLE)}" in text


@pytest.mark.parametrize("dim", [2, 3])
def test_wendland_is_normalised(dim):
    # int W dV = 1 (radial quadrature, float64): the normalisation of Dehnen & Aly 2012.
    h = 0.7
    r = np.linspace(0.0, 2 * h, 200001)
    q = r / h
    w = SIGMA[dim] / h**dim * (1 - q / 2) ** 4 * (1 + 2 * q)
    shell = 2 * np.pi * r if dim == 2 else 4 * np.pi * r**2
    assert abs(np.trapezoid(w * shell, r) - 1.0) < 1e-9


# --- density summation: partition of unity --------------------------------------------------
def lattice_sum(dim, hdx):
    g = np.arange(-4, 5)
    pts = np.stack(np.meshgrid(*([g] * dim), indexing="ij"), -1).reshape(-1, dim)
    q = np.sqrt(np.sum(pts**2, axis=1)) / hdx
    return SIGMA[dim] / hdx**dim * np.sum(np.where(q < 2, (1 - q / 2) ** 4 * (1 + 2 * q), 0.0))


@pytest.mark.parametrize("dim,hdx,tol", [(2, 1.3, 0.011), (2, 2.0, 0.0015), (3, 1.3, 0.010)])
def test_density_summation_on_lattice_gives_rest_density(device, dim, hdx, tol):
    cfg = SPHConfig(kind="tank", dim=dim, dx=A / 8, h_over_dx=hdx, fluid_size=(A, A, A),
                    tank_size=(A, A, A), boundary_layers=math.ceil(2 * hdx))
    sim = SPHSimulation(cfg, device=device)
    rho = sim.summation_density()
    s = sim.state()
    x = s["position"]
    # Particles whose whole support lies in the lattice (walls continue it; the top
    # is open): deeper than 2h below the free surface.
    top = sim.scene.counts[1] * cfg.dx
    full = s["fluid"] & (x[:, 1] < top - sim.params.support)
    assert full.sum() >= 8
    got = rho[full] / cfg.rho0
    expected = lattice_sum(dim, hdx)                 # the quadrature error, independently
    assert np.max(np.abs(got - expected)) < 1e-5     # float32 sums of ~20-80 terms
    assert np.max(np.abs(got - 1.0)) < tol
    # Shepard normalisation restores rho0 exactly on the lattice (fluid at rho0 here
    # only if the input density is uniform, so compare to the exact ratio instead).
    shep = sim.summation_density(shepard=True)
    assert np.all(np.isfinite(shep))


def test_shepard_on_uniform_density_is_exact(device):
    cfg = tank(res=8, alpha=0.1)
    sim = SPHSimulation(cfg, device=device)
    sim.state_.upload("density", np.full(sim.n, cfg.rho0))
    shep = sim.summation_density(shepard=True)
    # sum W / sum (W / rho0) = rho0 up to float32 rounding of the two sums
    assert np.max(np.abs(shep / cfg.rho0 - 1.0)) < 1e-6


# --- agreement with the numpy reference --------------------------------------------------------
@pytest.mark.parametrize("precision,tol", [("float64", 1e-10), ("float32", 1e-3)])
def test_steps_agree_with_numpy_reference(device, precision, tol):
    cfg = dambreak(res=10, verlet_euler_every=4)
    sim = SPHSimulation(cfg, device=device, precision=precision)
    sim.step(25)                                  # a moving column: viscosity acts
    ref = reference_of(sim)
    acc, drho, dt = ref.rates()
    for _ in range(6):                            # Verlet steps and one Euler step
        sim.step()
        ref.step()
        assert abs(sim.dt - ref.dt) <= tol * ref.dt
    s = sim.state()
    assert rel(s["position"], ref.position) < tol * 1e-2   # x = x + dt v: well conditioned
    assert rel(s["velocity"], ref.velocity) < tol
    assert rel(s["density"] - cfg.rho0, ref.density - cfg.rho0) < tol
    assert np.max(np.abs(acc[: sim.n_fluid])) > 1.0     # non-trivial forces were compared


def test_one_step_rates_agree(device):
    """The very first step (forward Euler) from the initial state, float64."""
    sim = SPHSimulation(dambreak(res=10), device=device, precision="float64")
    ref = reference_of(sim)
    sim.step()
    ref.step()
    s = sim.state()
    assert rel(s["velocity"], ref.velocity) < 1e-12
    assert sim.dt == pytest.approx(ref.dt, rel=1e-14)


def test_time_step_conditions(device):
    sim = SPHSimulation(dambreak(res=10), device=device, precision="float64")
    p = sim.params
    sim.step(30)
    ref = reference_of(sim)
    acc, drho, dt = ref.rates()
    sim.step()
    cfl = p.cfl * p.h / p.c0
    assert sim.dt <= cfl * (1 + 1e-12)                     # never above the bare CFL
    a_max = np.max(np.linalg.norm(acc[: sim.n_fluid], axis=1))
    assert sim.dt <= p.cforce * math.sqrt(p.h / a_max) * (1 + 1e-12)   # force condition
    assert sim.dt == pytest.approx(dt, rel=1e-12)
    slow = SPHSimulation(dambreak(res=10, dt_max=1e-6), device=device)
    slow.step()
    assert slow.dt == pytest.approx(1e-6, rel=1e-6)          # the user cap applies


# --- physics ----------------------------------------------------------------------------------
def settled_pressure_error(sim, samples=5):
    """Max over 8 depth layers of |<p> - rho0 g (H - <y>)| / (rho0 g H), <> over layer
    and over the last ``samples`` output intervals (averages out the residual sloshing)."""
    H = sim.scene.counts[1] * sim.config.dx
    g = abs(sim.config.gravity[1])
    acc = []

    def record(s, d):
        st = s.state()
        f = st["fluid"]
        acc.append((st["position"][f, 1], st["pressure"][f]))

    interval = sim.config.t_end / 20
    sim.run(interval=interval, callback=record)
    ys = np.concatenate([y for y, _ in acc[-samples:]])
    ps = np.concatenate([p for _, p in acc[-samples:]])
    bins = np.minimum((ys / H * 8).astype(int), 7)
    errs = [abs(ps[bins == b].mean() - sim.config.rho0 * g * (H - ys[bins == b].mean()))
            for b in range(8)]
    return max(errs) / (sim.config.rho0 * g * H)


@pytest.mark.parametrize("hdx,tol", [(1.3, 0.045), (1.5, 0.015)])
def test_tank_settles_to_hydrostatic_pressure(device, hdx, tol):
    sim = SPHSimulation(tank(res=16, h_over_dx=hdx, t_end=0.25), device=device)
    err = settled_pressure_error(sim)
    assert err < tol
    d = sim.diagnostics()
    assert d["left_tank"] == 0 and d["outside"] == 0
    assert d["kinetic_energy"] < 1e-6 * sim.config.rho0 * 9.81 * A**3   # at rest


def test_dambreak_does_not_leak_and_front_advances(device):
    # Through the impact on the far wall (T ~ 3) and the run-up (to T ~ 5).
    cfg = dambreak(res=10, t_end=5.0 / math.sqrt(2 * 9.81 / A), output_interval=0.01)
    sim = SPHSimulation(cfg, device=device)
    worst = {"left_tank": 0, "outside": 0}

    def watch(s, d):
        for k in worst:
            worst[k] = max(worst[k], d[k])

    times, fronts = sim.run(callback=watch)
    assert worst == {"left_tank": 0, "outside": 0}
    T, Z = dimensionless(times, fronts, A)
    assert Z[0] < 1.0 and Z.max() > 3.7                      # reached the far wall (Z = 4)
    d = sim.diagnostics()
    assert d["live"] == sim.n_fluid
    assert d["max_density_error"] < 0.1                      # weakly compressible still


@pytest.mark.slow
def test_surge_front_follows_martin_moyce(device):
    # Before the front reaches the far wall: within 0.35 a of the experiment (SPH runs
    # ahead of it early on: the experiment's gate is not instantaneous).
    cfg = dambreak(res=30, t_end=2.8 / math.sqrt(2 * 9.81 / A))
    sim = SPHSimulation(cfg, device=device)
    times, fronts = sim.run()
    T, Z = dimensionless(times, fronts, A)
    mm = MARTIN_MOYCE[MARTIN_MOYCE[:, 0] < T[-1]]
    assert np.max(np.abs(np.interp(mm[:, 0], T, Z) - mm[:, 1])) < 0.35


# --- determinism ---------------------------------------------------------------------------------
def test_bitwise_deterministic_across_work_group_sizes(device):
    states = []
    for local_size in (None, 8, 64, None):
        sim = SPHSimulation(dambreak(res=8), device=device, local_size=local_size)
        sim.step(45)
        s = sim.state()
        states.append([s[k].view(np.uint8) for k in ("position", "velocity", "density")]
                      + [np.array([sim.time]).view(np.uint8)])
    for other in states[1:]:
        for x, y in zip(states[0], other):
            assert np.array_equal(x, y)


def test_non_finite_state_raises(device):
    sim = SPHSimulation(dambreak(res=8), device=device)
    v = np.zeros((sim.n, 3))
    v[3, 1] = np.nan
    sim.state_.upload("velocity", v)
    with pytest.raises(NumericalError):
        sim.step(2)


# --- scene hook, files ----------------------------------------------------------------------------
@pytest.mark.parametrize("table,message", [
    ({"dx": -1.0}, "scenes/x.toml: sph.dx: must be > 0.0, got -1.0"),
    ({"speed": 3}, "scenes/x.toml: sph.speed: unknown key"),
    ({"kind": "pool"}, "scenes/x.toml: sph.kind: must be one of dambreak, tank"),
    ({"dim": 4}, "scenes/x.toml: sph.dim: must be one of 2, 3"),
    ({"fluid_size": [1.0, 1.0, 1.0]}, "scenes/x.toml: sph.fluid_size: must fit in tank_size"),
    ({"h_over_dx": 2.0}, "scenes/x.toml: sph.boundary_layers: must be >= ceil(2 h/dx) = 4"),
    ({"alpha": "0.1"}, "scenes/x.toml: sph.alpha: must be a number, got '0.1'"),
])
def test_from_dict_rejects_bad_tables(device, table, message):
    with pytest.raises(SceneError) as exc:
        SPHSimulation.from_dict(table, "scenes/x.toml", device=device)
    assert str(exc.value).startswith(message)


@pytest.mark.parametrize("name", ["dambreak", "tank"])
def test_bundled_scene_tables_load(name):
    data = tomllib.loads((SCENE_DIR / f"{name}.toml").read_text())
    assert isinstance(data["description"], str) and data["description"]
    cfg = SPHConfig.from_table(data["sph"], f"scenes/{name}.toml")
    assert cfg.kind == name
    params = SPHParameters.from_config(cfg)
    assert params.c0 > 5 * math.sqrt(2 * 9.81 * cfg.fluid_size[1])   # Mach < 0.2


def test_write_surge_front(tmp_path):
    t = np.linspace(0, 0.15, 31)
    front = A * (1 + 1.5 * (t * math.sqrt(2 * 9.81 / A)) ** 1.5 / 3)
    csv, png = tmp_path / "surge_front.csv", tmp_path / "surge_front.png"
    write_surge_front(str(csv), str(png), t, front, a=A, tank_length=4 * A)
    rows = csv.read_text().splitlines()
    assert rows[0] == "time_s,front_m,T,Z" and len(rows) == 32
    T, Z = map(float, rows[-1].split(",")[2:])
    assert T == pytest.approx(0.15 * math.sqrt(2 * 9.81 / A), rel=1e-5)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["surge_front.csv", "surge_front.png"]


# --- the stream rule for the SPH passes -------------------------------------------------------
def _bytes(queue, buf):
    host = np.empty(buf.size, dtype=np.uint8)
    cl.enqueue_copy(queue, host, buf)
    return host


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_sph_passes_follow_the_stream_rule(device, precision):
    """Outputs pre-filled with all-ones (a NaN no arithmetic makes) are all
    overwritten; every input buffer is bit-identical afterwards."""
    from streamsim.core.passes.base import StepUniforms
    sim = SPHSimulation(dambreak(res=8), device=device, precision=precision)
    sim.step(12)
    st, q = sim.state_, device.queue
    sim.summation_density()                       # builds the plain-summation pass
    density = sim._summation[False]
    sim.grid.update(st)
    u = StepUniforms(sim.dt, sim.time, sim.steps)
    for p in (sim.pack, sim.forces, *sim.reduce, sim.integrate, sim.shepard, density):
        p.arguments(st, u)                        # creates its scratch buffers
        outputs = [st.dst(a) for a in p.writes] + [st.scratch[s] for s in p.writes_scratch
                                                   if s in st.scratch]
        if p is sim.reduce[1]:
            outputs = [st.scratch["dt"]]
        inputs = ([st.src(a) for a in st.pairs] + list(st.constants.values())
                  + [st.scratch[s] for s in p.reads_scratch] + [sim.grid.cell_start])
        inputs = [b for b in inputs if all(b.int_ptr != o.int_ptr for o in outputs)]
        before = [_bytes(q, b) for b in inputs]
        for o in outputs:
            cl.enqueue_fill_buffer(q, o, np.uint8(0xFF), 0, o.size)
        p.enqueue(q, st, u)
        q.finish()
        for b, was in zip(inputs, before):
            assert np.array_equal(_bytes(q, b), was), f"{p.name} changed an input"
        for o in outputs:
            used = o.size
            if p is sim.reduce[0]:
                used = p.partials(st.n) * np.dtype(p.real).itemsize
            assert not np.any(np.all(_bytes(q, o)[:used].reshape(-1, 4) == 0xFF, axis=1)), \
                f"{p.name} left an output element unwritten"
