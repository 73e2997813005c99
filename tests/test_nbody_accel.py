"""The N-body gather (kernels/nbody_accelerate.cl, nbody_potential.cl) against numpy.

Every comparison is a relative norm against the float64 O(N^2) reference
(streamsim/families/nbody/reference.py) evaluated at the *same* positions the device
saw (float32 positions are rounded first), so only the kernel's arithmetic is
measured. Tolerances come from one helper, ``sum_tol``:

    each pair term carries a few ulp of rounding (r^-3 within 2 ulp, the
    subtractions, products and FMAs half an ulp each); the n terms of a sum
    are accumulated in VW lanes of n/VW terms, so independent errors grow like
    sqrt(n) ulp of the term magnitudes (Higham, Accuracy and Stability of
    Numerical Algorithms, sec. 4.2, probabilistic bound). We allow
    2 sqrt(n) ulp: a factor 2 for the cancellation between terms of opposite
    sign (|sum| < sum |terms|) in a Plummer sphere. Measured errors are ~2 ulp
    (float32 ~1e-7, float64 ~5e-16) at every n tested, 20-70x inside the bound.
"""
import math

import numpy as np
import pyopencl as cl
import pytest
from helpers import rel

from streamsim.core.passes.base import StepUniforms
from streamsim.core.state import AttributeSpec, DeviceState
from streamsim.errors import SceneError
from streamsim.families.nbody import reference as ref
from streamsim.families.nbody.passes import NBodyAccelerate, NBodyPotential, nbody_diagnostics

UNIFORMS = StepUniforms(0.0, 0.0, 0)
ULP = {"float32": 2.0 ** -24, "float64": 2.0 ** -53}   # unit roundoff
G, EPS = 1.3, 0.02


def sum_tol(precision: str, n: int) -> float:
    """Relative-norm bound for an n-term float sum; see the module docstring."""
    tol = 2.0 * math.sqrt(max(n, 1)) * ULP[precision]
    assert 0.0 < tol < 1e-3          # never vacuous
    return tol




def make_state(device, precision, x, v=None, m=None) -> DeviceState:
    n = len(x)
    specs = [AttributeSpec("position", 3), AttributeSpec("velocity", 3)]
    if m is not None:
        specs.append(AttributeSpec("mass", 1, pingpong=False))
    state = DeviceState(device.context, device.queue, n, specs, precision)
    state.upload("position", x)
    state.upload("velocity", np.zeros_like(x) if v is None else v)
    if m is not None:
        state.upload("mass", m)
    return state


def read(queue, buf, shape, precision):
    host = np.empty(shape, dtype=np.float32 if precision == "float32" else np.float64)
    cl.enqueue_copy(queue, host, buf)
    return host


def run_pass(device, p, state, local_size=None):
    p.build(device.context, state.precision)
    p.enqueue(device.queue, state, UNIFORMS, local_size)
    name = p.writes_scratch[0]
    shape = (state.n, 3) if name == "acceleration" else (state.n,)
    return read(device.queue, state.scratch[name], shape, state.precision)


def plummer(n, precision, seed=0):
    """A Plummer sphere at the precision's positions (rounded), as float64."""
    x, v = ref.plummer(n, seed=seed)
    dt = np.float32 if precision == "float32" else np.float64
    return x.astype(dt).astype(np.float64), v.astype(dt).astype(np.float64)


def masses(n, seed=1):
    return np.random.default_rng(seed).uniform(0.2, 2.0, n)


PRECISIONS = ["float32", "float64"]


# n = 1000 and 1537 are not multiples of the tile (1024 float, 512 double bodies) nor of
# the vector width; 2048 is: a partial last tile, and full tiles only.
@pytest.mark.parametrize("n", [1000, 1537, 2048])
@pytest.mark.parametrize("per_body", [False, True], ids=["equal-mass", "per-body-mass"])
@pytest.mark.parametrize("precision", PRECISIONS)
def test_accelerations_match_reference(device, precision, per_body, n):
    x, _ = plummer(n, precision, seed=n)
    m = masses(n) if per_body else None
    mass = 0.7
    p = NBodyAccelerate(G=G, eps=EPS, mass=mass, per_body_mass=per_body)
    got = run_pass(device, p, make_state(device, precision, x, m=m))
    want = ref.accelerations(x, G, EPS, mass * m if per_body else mass)
    assert rel(got, want, sum_tol(precision, n))


@pytest.mark.parametrize("precision", PRECISIONS)
def test_unsoftened_distinct_points(device, precision):
    # eps = 0 compiles the r^2 = 0 guard (UNSOFTENED): the self term must add exactly 0.
    # Points on a jittered lattice keep every pair apart (r >= 0.5), so no term is huge.
    rng = np.random.default_rng(5)
    g = np.stack(np.meshgrid(*[np.arange(9.0)] * 3, indexing="ij"), -1).reshape(-1, 3)
    x = g + rng.uniform(-0.25, 0.25, g.shape)
    x = x.astype(precision).astype(np.float64)
    p = NBodyAccelerate(G=G, eps=0.0, mass=1.0)
    assert p.defines["UNSOFTENED"]
    got = run_pass(device, p, make_state(device, precision, x))
    assert np.all(np.isfinite(got))
    assert rel(got, ref.accelerations(x, G, 0.0, 1.0), sum_tol(precision, len(x)))


def test_two_bodies_analytic(device):
    # One pair: a_0 = G m_1 d / (|d|^2 + eps^2)^(3/2) and a_1 = -(m_0/m_1) ... exactly opposite
    # momenta. One term, so the bound is a few ulp (r^-3 within 2 ulp, then 2 products).
    x = np.array([[0.1, -0.2, 0.3], [1.1, 0.6, -0.4]])
    m = np.array([2.0, 0.5])
    p = NBodyAccelerate(G=G, eps=EPS, per_body_mass=True)
    got = run_pass(device, p, make_state(device, "float64", x, m=m))
    d = x[1] - x[0]
    s = G / (d @ d + EPS ** 2) ** 1.5
    want = np.array([m[1] * s * d, -m[0] * s * d])
    assert np.max(np.abs(got - want) / np.abs(want)) < 8 * ULP["float64"]


@pytest.mark.parametrize("precision", PRECISIONS)
def test_compensated_is_as_good_or_better(device, precision):
    # Kahan summation removes the sqrt(n) growth of the sum itself; what is left is
    # the rounding of each term (a few ulp each, independent), so the bound no longer
    # grows with n: sum_tol(16) = 8 ulp, checked at n = 4000 (where sum_tol(n) is 126 ulp).
    n = 4000
    x, _ = plummer(n, precision, seed=7)
    want = ref.accelerations(x, G, EPS, 1.0)
    state = make_state(device, precision, x)
    plain = rel(run_pass(device, NBodyAccelerate(G=G, eps=EPS), state), want,
                sum_tol(precision, n))
    comp = rel(run_pass(device, NBodyAccelerate(G=G, eps=EPS, compensated=True), state), want,
               sum_tol(precision, 16))
    assert comp and plain
    assert comp.error <= plain.error * 1.05


@pytest.mark.parametrize("precision", PRECISIONS)
def test_momentum_conserved(device, precision):
    # Newton's third law: sum_i m_i a_i = 0 exactly; the device gets each a_i within
    # its relative bound tol, so |sum m_i a_i| <= tol * sum m_i |a_i| (a bound on the
    # round-off alone, since the exact sum is 0).
    n = 3000
    x, _ = plummer(n, precision, seed=11)
    m = masses(n)
    got = run_pass(device, NBodyAccelerate(G=G, eps=EPS, per_body_mass=True),
                   make_state(device, precision, x, m=m)).astype(np.float64)
    total = np.linalg.norm((m[:, None] * got).sum(axis=0))
    scale = np.sum(m * np.linalg.norm(got, axis=1))
    assert scale > 0
    assert total < sum_tol(precision, n) * scale


@pytest.mark.parametrize("local_size", [1, 13, 64, 256])
def test_any_local_size_gives_identical_bits(device, local_size):
    # Each work-item's sum order depends only on n and the tile, never on who copied
    # the tile, so every local size (even 1, or one that does not divide n) agrees bitwise.
    n = 777
    x, _ = plummer(n, "float32", seed=3)
    state = make_state(device, "float32", x)
    base = run_pass(device, NBodyAccelerate(G=G, eps=EPS), state, local_size=128)
    got = run_pass(device, NBodyAccelerate(G=G, eps=EPS), state, local_size=local_size)
    assert np.array_equal(got.view(np.uint32), base.view(np.uint32))


@pytest.mark.parametrize("variant", [
    {"NBODY_PORTABLE": True},                      # sqrt + divide, the non-AVX-512 path
    {"NBODY_PORTABLE": True, "VW": 1, "TILE": 64},  # scalar work-items, as for a GPU
    {"VW": 4, "TILE": 96},
], ids=["portable", "scalar", "vw4"])
@pytest.mark.parametrize("precision", PRECISIONS)
def test_kernel_variants(device, precision, variant):
    n = 1001
    x, _ = plummer(n, precision, seed=2)
    m = masses(n)
    want = ref.accelerations(x, G, EPS, m)
    got = run_pass(device, NBodyAccelerate(G=G, eps=EPS, per_body_mass=True,
                                           defines=dict(variant)),
                   make_state(device, precision, x, m=m))
    assert rel(got, want, sum_tol(precision, n))
    phi = run_pass(device, NBodyPotential(G=G, eps=EPS, per_body_mass=True,
                                          defines=dict(variant)),
                   make_state(device, precision, x, m=m))
    assert rel(phi, ref.potential(x, G, EPS, m), sum_tol(precision, n))


def test_fast_math_is_close(device):
    # FAST_MATH uses the 14-bit rsqrt estimate alone: each r^-3 within 3 * 2^-14, and
    # errors of both signs partly cancel in the sum, so 2e-4 (= 3 * 2^-14) bounds the norm.
    n = 1000
    x, _ = plummer(n, "float32", seed=4)
    got = run_pass(device, NBodyAccelerate(G=G, eps=EPS, fast_math=True),
                   make_state(device, "float32", x))
    assert rel(got, ref.accelerations(x, G, EPS, 1.0), 3 * 2.0 ** -14)


@pytest.mark.parametrize("per_body", [False, True], ids=["equal-mass", "per-body-mass"])
@pytest.mark.parametrize("precision", PRECISIONS)
def test_potential_matches_reference(device, precision, per_body):
    # Same bound as the accelerations (an n-term sum of few-ulp terms); all terms have
    # one sign, so there is no cancellation at all here.
    n = 1500
    x, _ = plummer(n, precision, seed=9)
    m = masses(n) if per_body else None
    p = NBodyPotential(G=G, eps=EPS, mass=0.9, per_body_mass=per_body)
    got = run_pass(device, p, make_state(device, precision, x, m=m))
    want = ref.potential(x, G, EPS, 0.9 * m if per_body else 0.9)
    assert np.all(want < 0)
    assert rel(got, want, sum_tol(precision, n))


@pytest.mark.parametrize("per_body", [False, True], ids=["equal-mass", "per-body-mass"])
@pytest.mark.parametrize("precision", PRECISIONS)
def test_diagnostics_match_reference(device, precision, per_body):
    # Sums of n terms in double on the device, of float terms: the float32 inputs are
    # rounded before the reference sees them, so what differs is the potential
    # (sum_tol) and the order of double sums (~n 2^-53, far below). Conserved
    # quantities that are ~0 (momentum) are compared against their natural scale.
    n = 1200
    x, v = plummer(n, precision, seed=12)
    m = masses(n) if per_body else None
    mass = None if per_body else 0.5
    state = make_state(device, precision, x, v, m)
    got = nbody_diagnostics(state, G, EPS, mass)
    want = ref.diagnostics(x, v, G, EPS, m if per_body else 0.5)
    tol = sum_tol(precision, n)
    mm = m if per_body else np.full(n, 0.5)
    scales = {"momentum": np.sum(mm * np.linalg.norm(v, axis=1)),
              "angular_momentum": np.sum(mm * np.linalg.norm(np.cross(x, v), axis=1)),
              "centre_of_mass": np.max(np.abs(x))}
    for key, value in want.items():
        family = key.rsplit("_", 1)[0]
        scale = scales.get(family, abs(value))
        assert scale > 0
        assert abs(got[key] - value) <= tol * scale, key
    assert got["total_energy"] == pytest.approx(got["kinetic_energy"] + got["potential_energy"])


def test_stream_rule(device):
    # Outputs pre-filled with all-ones (a NaN pattern): every element must be
    # overwritten; the position and mass buffers must be bit-identical afterwards.
    n = 600
    x, _ = plummer(n, "float32")
    state = make_state(device, "float32", x, m=masses(n))
    q = device.queue
    for p in (NBodyAccelerate(G=G, eps=EPS, per_body_mass=True),
              NBodyPotential(G=G, eps=EPS, per_body_mass=True)):
        p.build(device.context, "float32")
        p.enqueue(q, state, UNIFORMS)             # allocates the scratch buffer
        out = state.scratch[p.writes_scratch[0]]
        cl.enqueue_fill_buffer(q, out, np.uint8(0xFF), 0, out.size)
        inputs = [state.src("position"), state.constants["mass"]]
        before = [read(q, b, (b.size // 4,), "float32").view(np.uint32) for b in inputs]
        p.enqueue(q, state, UNIFORMS)
        q.finish()
        for b, old in zip(inputs, before):
            assert np.array_equal(read(q, b, (b.size // 4,), "float32").view(np.uint32), old)
        words = read(q, out, (out.size // 4,), "float32").view(np.uint32)
        assert not np.any(words == 0xFFFFFFFF), f"{p.name} left elements unwritten"


def test_pass_declarations():
    p = NBodyAccelerate(G=1.0, eps=0.1)
    assert p.gather and p.reads == ("position",) and p.writes_scratch == ("acceleration",)
    assert p.reads_constant == () and not p.defines["PER_BODY_MASS"]
    q = NBodyAccelerate(G=1.0, eps=0.1, per_body_mass=True)
    assert q.reads_constant == ("mass",) and q.defines["PER_BODY_MASS"]


@pytest.mark.parametrize("eps", [-0.1, float("nan"), float("inf")])
def test_bad_softening_is_a_scene_error(eps):
    with pytest.raises(SceneError):
        NBodyAccelerate(G=1.0, eps=eps)


def test_softening_too_small_for_float32(device):
    # eps^-3 must be a finite float32 (eps > ~1.4e-13), else the self term overflows.
    p = NBodyAccelerate(G=1.0, eps=1e-14)
    with pytest.raises(SceneError):
        p.build(device.context, "float32")
    p.build(device.context, "float64")              # fine in double
    with pytest.raises(SceneError):                 # and 1e-200 too small even there
        NBodyAccelerate(G=1.0, eps=1e-200).build(device.context, "float64")
