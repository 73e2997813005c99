// sph_pack: the sorted state as structure-of-arrays, with 1/sqrt(rho) and p/rho^2.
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
                       __global const real *restrict position, __global const real *restrict velocity,
                       __global const real *restrict density, __global real *restrict soa) {
    const uint i = get_global_id(0);
    if (i >= stride) return;
    real3 x = (real3)(0), v = (real3)(0);
    real rho = SPH_RHO0;
    if (i < n) {
        x = LOAD3(position, i);
        v = LOAD3(velocity, i);
        rho = density[i];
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
