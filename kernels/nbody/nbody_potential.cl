// nbody_potential.cl: each body's softened gravitational potential energy.
//
//     phi_i = -G m_i sum_{j != i} m_j / (|x_j - x_i|^2 + eps^2)^(1/2)        (2)
//
// (streamsim/reference/nbody.py, eq. 2); the total potential energy is
// 0.5 * sum_i phi_i (nbody_diagnostics). Work-item i writes only potential[i].
// The j == i term is excluded by index, so it is left out with softening too.
//
// Arguments, always in this order:
//   const uint n                     number of bodies
//   const real G                     gravitational constant
//   const real eps2                  softening length squared (0 needs UNSOFTENED)
//   const real mass                  the mass of every body; with PER_BODY_MASS a
//                                    factor on mass_of[] (pass 1)
//   __global const real *position    (n, 3) packed
//   __global const real *mass_of     (n,): this argument exists only with PER_BODY_MASS
//   __global real *potential         (n,), written at i by work-item i
//
// Local size: any (as nbody_accelerate.cl). Defines: PER_BODY_MASS, UNSOFTENED
// (coincident distinct bodies then add 0, not -inf), COMPENSATED, FAST_MATH,
// TILE, VW, NBODY_PORTABLE.
#include "common.h"
#include "nbody.h"

#if VW == 1
#define NBODY_IOTA ((ivec)0)
#elif VW == 2
#define NBODY_IOTA ((ivec)(0, 1))
#elif VW == 4
#define NBODY_IOTA ((ivec)(0, 1, 2, 3))
#elif VW == 8
#define NBODY_IOTA ((ivec)(0, 1, 2, 3, 4, 5, 6, 7))
#elif VW == 16
#define NBODY_IOTA ((ivec)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15))
#endif

__kernel void nbody_potential(const uint n, const real G, const real eps2, const real mass,
                              __global const real *position,
#ifdef PER_BODY_MASS
                              __global const real *mass_of,
#endif
                              __global real *potential) {
    NBODY_PROLOGUE
    const ivec self = (ivec)ii;
    vec acc = 0;
#ifdef COMPENSATED
    vec comp = 0;
#endif
    for (uint base = 0; base < n; base += TILE) {
        const uint rem = n - base;
        barrier(CLK_LOCAL_MEM_FENCE);
        nbody_fill_tile(tx, ty, tz, tw, base, n, lid, lsz, position, mass_of, 1);
        barrier(CLK_LOCAL_MEM_FENCE);
        const uint count = rem < TILE ? (rem + VW - 1) / VW : NT;
        for (uint t = 0; t < NBODY_PRIVATE_COUNT(count, lid); ++t) {
            const vec dx = tx[t] - xi, dy = ty[t] - yi, dz = tz[t] - zi;
            const vec r2 = e2 + dx * dx + dy * dy + dz * dz;
            vec s = nbody_inv_r(r2) * tw[t];
#ifdef UNSOFTENED
            s = r2 > (real)0 ? s : (vec)0;
#endif
            const ivec j = (ivec)(base + t * VW) + NBODY_IOTA;
            s = j == self ? (vec)0 : s;
#ifdef COMPENSATED
            const vec y = s - comp;
            const vec sum = acc + y;
            comp = (sum - acc) - y;
            acc = sum;
#else
            acc += s;
#endif
        }
    }
    if (i < n) {
#ifdef COMPENSATED
        acc -= comp;
#endif
#ifdef PER_BODY_MASS
        const real mi = mass * mass_of[i];
#else
        const real mi = mass;
#endif
        potential[i] = -G * mi * mass * nbody_hsum(acc);
    }
}
