// sph_timestep: min-reduction of the per-particle time-step limits.
//
// Work-item g takes the minimum of limits g*chunk .. g*chunk+chunk-1 (and cap,
// the viscous and user limits) serially. Called twice: n -> partials -> one value,
// which sph_integrate reads. min is exact and order-free, so dt is bitwise the
// same for any work-group size; no atomics.
#include "common.h"

__kernel void sph_timestep(const uint n, const uint chunk, const real cap,
                           __global const real *restrict limits, __global real *restrict out) {
    const uint g = get_global_id(0);
    const uint lo = g * chunk;
    if (lo >= n && g != 0) return;
    real m = cap;
    const uint hi = lo + chunk < n ? lo + chunk : n;
    for (uint i = lo; i < hi; ++i)   // fmin(m, limit) without the call (NaN limits skipped alike)
        m = limits[i] < m ? limits[i] : m;
    out[g] = m;
}
