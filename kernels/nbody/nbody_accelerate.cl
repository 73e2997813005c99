// nbody_accelerate.cl: softened all-pairs gravity, the gather pass.
//
//     a_i = G sum_j m_j (x_j - x_i) / (|x_j - x_i|^2 + eps^2)^(3/2)          (1)
//
// (streamsim/reference/nbody.py, eq. 1). Work-item i reads every body and
// writes only row i of `acceleration`; the self term is 0 because x_i - x_i = 0.
//
// Arguments, always in this order:
//   const uint n                     number of bodies
//   const real G                     gravitational constant
//   const real eps2                  softening length squared, eps^2 (0 needs UNSOFTENED)
//   const real mass                  the mass of every body; with PER_BODY_MASS a
//                                    factor on mass_of[] (pass 1)
//   __global const real *position    (n, 3) packed
//   __global const real *mass_of     (n,) masses: this argument exists only with PER_BODY_MASS
//   __global real *acceleration      (n, 3) packed, written at row i by work-item i
//
// Local size: any. The tile copy is strided by get_local_size(0) and the global
// size may be rounded up past n: work-items with i >= n help copy tiles (they
// cannot return before the barriers) and write nothing.
//
// Defines: PER_BODY_MASS; UNSOFTENED (eps = 0: a pair at distance 0 adds 0);
// COMPENSATED (Kahan summation of every term, per vector lane); FAST_MATH;
// TILE, VW, NBODY_PORTABLE (see nbody.h, which also says why the loop is
// written as it is for PoCL).
//
// Cost per 16 float pairs (one vector iteration): 3 sub, 3 FMA for r^2, r^-3
// (AVX-512: rsqrt14 + 6 multiply/FMA, see nbody.h), 3 FMA to accumulate: 16
// vector instructions on two FMA ports, ~10 cycles (llvm-mca icelake-server),
// which is what bounds the kernel (up to ~9-10 G pairs/s on the 2-core
// AVX-512 machine when it is quiet). The 20-flop convention counts each pair
// as 20 flops whatever the instructions.
#include "common.h"
#include "nbody.h"

#ifdef COMPENSATED
// Kahan: `comp` carries minus the rounding error of `sum`; the true sum is sum - comp.
#define NBODY_ADD(sum, comp, term)                                     \
    {                                                                  \
        const vec y_ = (term) - comp;                                  \
        const vec t_ = sum + y_;                                       \
        comp = (t_ - sum) - y_;                                        \
        sum = t_;                                                      \
    }
#else
#define NBODY_ADD(sum, comp, term) sum += (term);
#endif

#ifdef UNSOFTENED
#define NBODY_GUARD(s, r2) s = (r2) > (real)0 ? (s) : (vec)0;
#else
#define NBODY_GUARD(s, r2)
#endif

// `count` vectors of the current tile; WEIGHT is empty (equal masses, full
// tile) or `* tw[t]` (masses, or the 0/1 weights of the last, partial tile).
#define NBODY_TILE_LOOP(count, WEIGHT)                                 \
    for (uint t = 0; t < (count); ++t) {                               \
        const vec dx = tx[t] - xi, dy = ty[t] - yi, dz = tz[t] - zi;   \
        const vec r2 = e2 + dx * dx + dy * dy + dz * dz;               \
        vec s = nbody_inv_r3(r2) WEIGHT;                               \
        NBODY_GUARD(s, r2)                                             \
        NBODY_ADD(ax, cx, s * dx)                                      \
        NBODY_ADD(ay, cy, s * dy)                                      \
        NBODY_ADD(az, cz, s * dz)                                      \
    }

__kernel void nbody_accelerate(const uint n, const real G, const real eps2, const real mass,
                               __global const real *position,
#ifdef PER_BODY_MASS
                               __global const real *mass_of,
#endif
                               __global real *acceleration) {
    NBODY_PROLOGUE
    vec ax = 0, ay = 0, az = 0;
#ifdef COMPENSATED
    vec cx = 0, cy = 0, cz = 0;
#endif
    for (uint base = 0; base < n; base += TILE) {
        const uint rem = n - base;
#ifdef PER_BODY_MASS
        const int weighted = 1;
#else
        const int weighted = rem < TILE;
#endif
        barrier(CLK_LOCAL_MEM_FENCE);
        nbody_fill_tile(tx, ty, tz, tw, base, n, lid, lsz, position, mass_of, weighted);
        barrier(CLK_LOCAL_MEM_FENCE);
        if (weighted) {
            const uint count = rem < TILE ? (rem + VW - 1) / VW : NT;
            NBODY_TILE_LOOP(NBODY_PRIVATE_COUNT(count, lid), * tw[t])
        } else {
            NBODY_TILE_LOOP(NBODY_PRIVATE_COUNT(NT, lid), )
        }
    }
    if (i < n) {
#ifdef COMPENSATED
        ax -= cx;
        ay -= cy;
        az -= cz;
#endif
        const real gm = G * mass;
        acceleration[3 * i] = gm * nbody_hsum(ax);
        acceleration[3 * i + 1] = gm * nbody_hsum(ay);
        acceleration[3 * i + 2] = gm * nbody_hsum(az);
    }
}
