"""The fountain-like per-particle pipeline in numpy, written for speed: the benchmark's baseline.

``streamsim bench throughput`` compares the OpenCL engine against this class,
so it has to be what a competent numpy user would write, not a strawman:
every operation is a ufunc with ``out=`` into preallocated arrays, nothing
allocates per step except the index list of particles that hit a plane, and
there is no Python loop over particles. The Python loop in ``step`` is over
*chunks* of ``chunk`` particles (16 Ki by default): kick, drift and the first
plane's test run on a chunk while its rows and the scratch rows are in the
L1/L2 cache, about twice as fast on this machine as whole-array passes, where
every temporary is a round trip to L3/DRAM (cache blocking, the reason
numexpr evaluates in blocks). numpy's elementwise loops are single-threaded,
and nothing here calls BLAS, so thread settings do not matter.

Costs measured on the 2-core benchmark machine, which set the choices below:
a (m, 1) x (3,) broadcast or a (3,) row broadcast runs numpy's inner loop over
3 elements and is 5-10x slower than a contiguous op, so per-row factors are
applied one strided column at a time and g h is added as a (chunk, 3) block;
``np.take``/``put`` on a one-item-per-row view gather and scatter rows 3-5x
faster than ``x[idx]``; BLAS ``matmul`` for x.n rounds differently with the
row count (FMA or not), so dot products are written as elementwise ufuncs and
results are bit-identical for any chunk size and either response path.

Two regimes are slow in numpy, and the benchmark scene should say which it
is in: (1) a resting layer on a plane is hit every step, and the response is
gather/scatter (about 100 ns per hit row) or, above ``_DENSE_FRACTION`` of
the particles, masked arithmetic on strided columns; (2) with friction, the
tangential velocity of a resting particle shrinks by (1 - f) per step and
becomes a float32 subnormal after log(1.2e-38)/log(1 - f) contact steps (840
at f = 0.1): subnormal arithmetic is ~100x slower on x86, in numpy and in
PoCL (whose float config reports DENORM) alike.

One step, for every particle (semantics of the engine's default integrator,
``symplectic_euler`` in streamsim/core/integrators.py, with drag applied by its
exact flow, half before and half after the kick):

1. kick, v' = g - k1 v - k2 |v| v: ``v <- D(h/2) v``, ``v <- v + g h``,
   ``v <- D(h/2) v`` with the exact drag flow over a time ``tau``
       D(tau) v = v exp(-k1 tau) / (1 + k2 |v| tau phi1(k1 tau)),
       phi1(z) = (1 - exp(-z)) / z,
   the solution of s' = -k1 s - k2 s^2 for the speed s along a fixed direction
   (Bernoulli equation; with k2 = 0 it is one multiply by exp(-k1 h) per half,
   folded into a single affine map ``v <- c v + b``);
2. drift (symplectic Euler): ``x <- x + h v``;
3. planes, for each plane in order (point p, unit normal n towards the allowed
   side): d = (x - p).n; where d < 0 the particle is put back on the plane,
   ``x <- x - d n``, and if it is also approaching (v.n < 0) it bounces:
   the normal velocity is reversed and scaled by the restitution e, the
   tangential one scaled by (1 - friction f):
       v <- (1 - f) (v - (v.n) n) - e (v.n) n = (1 - f) v - (1 - f + e)(v.n) n.
   Few hits: the hit rows are gathered, updated and scattered back; many
   (a resting layer): masked arithmetic over all rows. Both evaluate the same
   expression per element, so the result does not depend on the path;
4. emitter (optional): ``age += h``; a particle with ``age >= lifetime`` is
   reborn at the emitter centre with a velocity in the emitter's cone, a new
   lifetime and age 0, so that after every step ``age`` is the time since
   birth (numpy's Generator: statistically, not bit-, equal to the engine's
   counter-based draws).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["FountainEmitter", "NumpyFountain"]

# Fraction of the particles above which a plane's response switches from
# gather/update/scatter of the hit rows to masked arithmetic over all rows:
# the masked path costs about a dozen whole-array passes (half of them strided
# columns, ~1 ns per element) whatever the hit count, gather/scatter about
# 100 ns per hit; they cross between 20% and 30% (measured with 2^20 particles
# on the 2-core benchmark machine, resting layers of 5% to 50%).
_DENSE_FRACTION = 0.25


def _phi1(z: float) -> float:
    """(1 - exp(-z)) / z, 1 at z = 0, without cancellation (expm1)."""
    return 1.0 if z == 0.0 else float(-np.expm1(-z) / z)


@dataclass(frozen=True)
class FountainEmitter:
    """A point emitter: births at ``center`` with speed in [speed_min, speed_max] inside a
    cone of half-angle ``cone_angle`` (degrees) about ``direction``, lifetimes uniform in
    [lifetime_min, lifetime_max]."""
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    direction: tuple[float, float, float] = (0.0, 1.0, 0.0)
    cone_angle: float = 15.0
    speed_min: float = 4.0
    speed_max: float = 5.0
    lifetime_min: float = 1.5
    lifetime_max: float = 2.5


class NumpyFountain:
    """N particles under uniform gravity, linear and quadratic drag, one or more planes.

    ``plane_point``/``plane_normal`` are (3,) for one plane or (P, 3) for several
    (normals are normalised here). State: ``position``, ``velocity`` (N, 3) and,
    with an emitter, ``age``, ``lifetime`` (N,), all of ``dtype``. Without an
    emitter the particles start uniformly in the box (-1, 0, -1) + [0, 2]^3 about
    the first plane's point, with velocities uniform in [-1, 1]^3; with one, at
    their ballistic state for ages spread over their lifetimes. ``set_state``
    replaces position and velocity. ``chunk``: particles per cache block.
    """

    def __init__(self, n: int, g=(0.0, -9.81, 0.0), k_linear: float = 0.0,
                 k_quadratic: float = 0.0, plane_point=(0.0, 0.0, 0.0),
                 plane_normal=(0.0, 1.0, 0.0), restitution: float = 0.5,
                 friction: float = 0.0, dt: float = 1e-3, dtype=np.float32,
                 emitter: FountainEmitter | None = None, chunk: int = 16384, seed: int = 0):
        if n < 1 or chunk < 1:
            raise ValueError("n and chunk must be >= 1")
        if k_linear < 0 or k_quadratic < 0:
            raise ValueError("drag coefficients must be >= 0")
        self.n, self.dt, self.dtype = int(n), float(dt), np.dtype(dtype)
        self.chunk = min(int(chunk), self.n)
        self.k_linear, self.k_quadratic = float(k_linear), float(k_quadratic)
        self.restitution, self.friction = float(restitution), float(friction)
        self.emitter = emitter
        self.rng = np.random.default_rng(seed)
        real = self.dtype.type

        points = np.atleast_2d(np.asarray(plane_point, dtype=np.float64))
        normals = np.atleast_2d(np.asarray(plane_normal, dtype=np.float64))
        if points.shape != normals.shape or points.shape[1] != 3:
            raise ValueError("plane_point and plane_normal must both be (3,) or (P, 3)")
        normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
        self.plane_normals = normals.astype(self.dtype)
        # Per plane: normal, offset p.n (d = x.n - p.n < 0 is tested as x.n < p.n, the
        # same in IEEE arithmetic) and the nonzero components (k, n_k) of the normal.
        self._planes = [(nn, real(np.dot(p, nn64)), [(k, nn[k]) for k in range(3) if nn[k] != 0])
                        for p, nn64, nn in zip(points, normals, self.plane_normals)]

        h = self.dt
        self.g = np.asarray(g, dtype=np.float64)
        half = np.exp(-self.k_linear * h / 2)              # exp(-k1 h/2), step 1
        # Quadratic drag needs |v| before and after the kick; without it the whole
        # kick is the affine map v <- half^2 v + half h g.
        self._scale = real(half * half)
        self._half = real(half)
        self._quad = real(self.k_quadratic * (h / 2) * _phi1(self.k_linear * h / 2))
        shift = (half if self.k_quadratic == 0.0 else 1.0) * h * self.g
        # g h added as rows of a (chunk, 3) block: a contiguous add (a (3,) broadcast runs
        # numpy's inner loop over 3 elements at a time and is ~10x slower).
        self._shift_rows = np.tile(shift.astype(self.dtype), (self.chunk, 1))
        self._h = real(h)
        self._keep_t = real(1.0 - self.friction)
        self._bounce = real(-(1.0 - self.friction + self.restitution))

        c, n = self.chunk, self.n
        self._tmp3 = np.empty((c, 3), self.dtype)            # per-chunk scratch
        self._s = np.empty(c, self.dtype)
        self._s2 = np.empty(c, self.dtype)
        self._xn = np.empty(n, self.dtype)                   # x.n for the plane being tested
        self._hit = np.empty(n, bool)
        self._col = np.empty(n, self.dtype)
        self._full = (np.empty(n, self.dtype), self._col, np.empty(n, self.dtype),
                      np.empty(n, bool), np.empty(n, bool))  # dense-path scratch

        self.position = np.empty((n, 3), self.dtype)
        self.velocity = np.empty((n, 3), self.dtype)
        self._row_dtype = np.dtype((np.void, 3 * self.dtype.itemsize))
        self._rows_x = self.position.view(self._row_dtype).reshape(n)   # one item per row
        self._rows_v = self.velocity.view(self._row_dtype).reshape(n)
        if emitter is not None:
            axis = np.asarray(emitter.direction, np.float64)
            axis = axis / np.linalg.norm(axis)
            helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
            u = np.cross(axis, helper)
            u /= np.linalg.norm(u)
            self._frame = (axis, u, np.cross(axis, u))       # cone axis and two orthonormals
            self.age = np.empty(n, self.dtype)
            self.lifetime = np.empty(n, self.dtype)
            self._dead = np.empty(n, bool)
            self._birth(np.arange(n))
            # Near steady state from the start: ages spread over each lifetime, with the
            # ballistic state a particle of that age would have (gravity only); one that
            # would be below the first plane has landed and lies on it at rest.
            self.age[:] = self.rng.random(n) * self.lifetime
            a = self.age.astype(np.float64)[:, None]
            x = self.position + self.velocity * a + 0.5 * self.g * a * a
            v = self.velocity + self.g * a
            p0, n0 = points[0], normals[0]
            d = (x - p0) @ n0
            landed = d < 0
            x[landed] -= d[landed, None] * n0
            v[landed] = 0.0
            self.position[:], self.velocity[:] = x, v
        else:
            lo = points[0] + np.array([-1.0, 0.0, -1.0])
            self.position[:] = lo + self.rng.random((n, 3)) * 2.0
            self.velocity[:] = self.rng.uniform(-1.0, 1.0, (n, 3))
        self.steps_taken = 0

    # -- state -------------------------------------------------------------------
    def set_state(self, position, velocity) -> None:
        self.position[:] = position
        self.velocity[:] = velocity

    def _birth(self, idx: np.ndarray) -> None:
        """New particles at indices ``idx``: emitter centre, velocity uniform (by solid
        angle) in the cone, speed and lifetime uniform in their ranges, age 0."""
        e, (axis, u, w), k = self.emitter, self._frame, idx.size
        cos_max = np.cos(np.radians(e.cone_angle))
        cos_t = 1.0 - self.rng.random(k) * (1.0 - cos_max)
        sin_t = np.sqrt(np.maximum(0.0, 1.0 - cos_t * cos_t))
        phi = self.rng.random(k) * (2 * np.pi)
        speed = e.speed_min + self.rng.random(k) * (e.speed_max - e.speed_min)
        dirs = (cos_t[:, None] * axis + (sin_t * np.cos(phi))[:, None] * u
                + (sin_t * np.sin(phi))[:, None] * w)
        self.position[idx] = e.center
        self.velocity[idx] = speed[:, None] * dirs
        self.age[idx] = 0
        self.lifetime[idx] = e.lifetime_min + self.rng.random(k) * (e.lifetime_max - e.lifetime_min)

    # -- the step ----------------------------------------------------------------
    def step(self, steps: int = 1) -> None:
        x, v, xn, hit = self.position, self.velocity, self._xn, self._hit
        (_, offset0, terms0), rest = self._planes[0], self._planes[1:]
        for _ in range(steps):
            for lo in range(0, self.n, self.chunk):                          # steps 1-3
                hi = min(lo + self.chunk, self.n)
                self._kick_drift(x[lo:hi], v[lo:hi], hi - lo)
                # The first plane's test while the chunk is in cache: x.n < p.n <=> d < 0.
                self._dot(x[lo:hi], terms0, xn[lo:hi], self._s[:hi - lo])
                np.less(xn[lo:hi], offset0, out=hit[lo:hi])
            self._respond(self._planes[0])
            for plane in rest:
                _, offset, terms = plane
                self._dot(x, terms, xn, self._col)
                np.less(xn, offset, out=hit)
                self._respond(plane)
            if self.emitter is not None:                                      # step 4
                np.add(self.age, self._h, out=self.age)
                dead = np.greater_equal(self.age, self.lifetime, out=self._dead)
                if dead.any():
                    self._birth(np.flatnonzero(dead))
            self.steps_taken += 1

    @staticmethod
    def _dot(rows: np.ndarray, terms, out: np.ndarray, scratch: np.ndarray) -> np.ndarray:
        """rows . n over the nonzero components of n, left to right, as elementwise
        ufuncs: a BLAS matmul would be faster but rounds differently (FMA or not)
        depending on the row count, so results would depend on chunk size."""
        k, nk = terms[0]
        np.multiply(rows[:, k], nk, out=out)
        for k, nk in terms[1:]:
            np.multiply(rows[:, k], nk, out=scratch)
            np.add(out, scratch, out=out)
        return out

    def _kick_drift(self, x: np.ndarray, v: np.ndarray, m: int) -> None:
        if self.k_quadratic == 0.0:                                           # step 1
            np.multiply(v, self._scale, out=v)
        else:
            self._drag(v, m)
        np.add(v, self._shift_rows[:m], out=v)
        if self.k_quadratic != 0.0:
            self._drag(v, m)
        tmp = np.multiply(v, self._h, out=self._tmp3[:m])                      # step 2
        np.add(x, tmp, out=x)

    def _drag(self, v: np.ndarray, m: int) -> None:
        """v <- D(h/2) v with quadratic drag: v *= exp(-k1 h/2) / (1 + quad |v|)."""
        s, s2 = self._s[:m], self._s2[:m]
        np.multiply(v[:, 0], v[:, 0], out=s)                                  # |v|^2
        for k in (1, 2):
            np.multiply(v[:, k], v[:, k], out=s2)
            np.add(s, s2, out=s)
        np.sqrt(s, out=s)
        np.multiply(s, self._quad, out=s)
        np.add(s, 1, out=s)
        np.divide(self._half, s, out=s2)
        for k in range(3):                  # column-wise: see _bounce_rows on broadcasts
            np.multiply(v[:, k], s2, out=v[:, k])

    def _respond(self, plane) -> None:
        """Step 3 for one plane, given ``_xn`` = x.n and ``_hit`` = (x.n < p.n)."""
        if not self._hit.any():
            return
        _, offset, terms = plane
        idx = np.flatnonzero(self._hit)
        if idx.size > _DENSE_FRACTION * self.n:
            # Many hits (a resting layer): masked arithmetic over all rows.
            d = np.subtract(self._xn, offset, out=self._xn)
            self._bounce_rows(self.position, self.velocity, d, terms, self._hit, self._full)
            return
        # Few hits: gather the hit rows, update them, scatter them back. Rows are
        # gathered with np.take and scattered with put on a one-item-per-row (void)
        # view, 3-5x faster than x[idx] and x[idx] = ... on (n, 3) arrays.
        xi = np.take(self.position, idx, axis=0)
        vi = np.take(self.velocity, idx, axis=0)
        d = np.take(self._xn, idx)
        np.subtract(d, offset, out=d)
        m = idx.size
        scratch = (np.empty(m, self.dtype), np.empty(m, self.dtype), np.empty(m, self.dtype),
                   np.empty(m, bool), np.empty(m, bool))
        self._bounce_rows(xi, vi, d, terms, None, scratch)
        self._rows_x.put(idx, xi.view(self._row_dtype).reshape(-1))
        self._rows_v.put(idx, vi.view(self._row_dtype).reshape(-1))

    def _bounce_rows(self, x, v, d, terms, hit, scratch) -> None:
        """The plane response on rows x, v (views of the state or gathered copies) with
        signed distances d; ``hit`` masks the rows that penetrate (None: all do). One
        column at a time: a strided column op runs numpy's inner loop over the rows,
        while a (m, 1) x (3,) broadcast runs it over 3 elements and is several times
        slower. Both paths of ``_respond`` run this same expression per element,
        x - d n and v s + (bounce v.n [approaching]) n with s = keep where it bounces,
        else 1, so the result does not depend on which ran."""
        vn, col, scale, approach, other = scratch
        if hit is not None:
            np.minimum(d, 0, out=d)                              # 0 where it does not penetrate
        self._dot(v, terms, vn, col)
        np.less(vn, 0, out=approach)
        if hit is not None:
            np.logical_and(approach, hit, out=approach)
        np.multiply(vn, self._bounce, out=vn)
        np.multiply(vn, approach, out=vn)                        # 0 where it does not bounce
        if self._keep_t != 1:
            # keep * [approaching] + [not approaching]: keep or 1 exactly, and branch-free
            # (copyto(..., where=mask) on a random mask is ~10x slower).
            np.multiply(approach, self._keep_t, out=scale)
            np.add(scale, np.logical_not(approach, out=other), out=scale)
        else:
            scale = None
        normal = dict(terms)
        for k in range(3):
            nk = normal.get(k)
            if nk is not None:                  # a unit component needs no multiply (x 1 is exact)
                np.subtract(x[:, k], d if nk == 1 else np.multiply(d, nk, out=col), out=x[:, k])
            if scale is not None:
                np.multiply(v[:, k], scale, out=v[:, k])
            if nk is not None:
                np.add(v[:, k], vn if nk == 1 else np.multiply(vn, nk, out=col), out=v[:, k])

    # -- the traffic model -------------------------------------------------------
    def bytes_per_step(self) -> int:
        """Bytes a fused one-kernel step must move: every attribute read once and written
        once (position and velocity, 3 components each; age read and written and lifetime
        read, with an emitter). Births and the plane response touch a small fraction of
        rows and are not counted. This is the same model the engine's plan reports, so
        GB/s from either side are comparable and bounded by the triad."""
        per = 2 * 3 + 2 * 3
        if self.emitter is not None:
            per += 2 + 1
        return self.n * per * self.dtype.itemsize
