// sph_pack: the sorted state as structure-of-arrays, with 1/sqrt(rho) and p/rho^2,
// and the particle ids in sorted order.
//
// The state is read through the grid's permutation (sorted slot i holds the particle
// at perm[i]; the identity when the state was reordered, on Shepard steps): the step
// does not reorder the state, so the one pass that writes it, sph_integrate, and this
// one read it through the permutation, and the gather reads this sorted copy.
//
// sph_forces reads LANES neighbours at a time with vloadN, which needs each
// component contiguous: x[], y[], (z[]), vx[], vy[], (vz[]), 1/sqrt(rho)[], p/rho^2[],
// each `stride` long (n rounded up, plus LANES of padding so a vector load that
// starts inside a run never reads past the buffer; padded lanes are masked).
// Computing the Tait pressure term and 1/sqrt(rho) here, once per particle, saves
// the EOS and two divisions per neighbour pair. A stream pass: work-item i writes slot i of each
// field (i < stride; slots >= n get harmless padding).
#include "sph.h"

__kernel void sph_pack(const uint n, const uint stride, __constant real *P,
                       __global const uint *restrict perm,
                       __global const real *restrict position, __global const real *restrict velocity,
                       __global const real *restrict density, __global const uint *restrict id,
                       __global real *restrict soa, __global uint *restrict sorted_id) {
    const uint i = get_global_id(0);
    if (i >= stride) return;
    real3 x = (real3)(0), v = (real3)(0);
    real rho = SPH_RHO0;
    if (i < n) {
        const uint p = perm[i];        // sorted slot i holds the particle now at p
        x = LOAD3(position, p);
        v = LOAD3(velocity, p);
        rho = density[p];
        sorted_id[i] = id[p];
    }
    uint k = 0;
    soa[k++ * stride + i] = x.x;
    soa[k++ * stride + i] = x.y;
#if SPH_DIM == 3
    soa[k++ * stride + i] = x.z;
#endif
    soa[k++ * stride + i] = v.x;
    soa[k++ * stride + i] = v.y;
#if SPH_DIM == 3
    soa[k++ * stride + i] = v.z;
#endif
    soa[k++ * stride + i] = (real)1 / SQRT(rho);
    soa[k++ * stride + i] = tait_pressure(rho, P) / (rho * rho);
}
