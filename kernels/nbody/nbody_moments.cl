// nbody_moments.cl: chunked partial sums for the N-body diagnostics.
//
// Work-item g sums bodies g*chunk .. min(n, g*chunk+chunk)-1 serially and
// writes row g of `out` (NMOMENTS values):
//     0  sum m |v|^2        1  sum phi            2-4   sum m v
//     5-7  sum m x cross v  8-10  sum m x         11    sum m
// streamsim/nbody.py adds the few rows in float64 on the host. The order of
// every sum is fixed by n and chunk, so the result is bitwise the same for
// any work-group size; no atomics. Sums are in double where the device has
// fp64 (ACC_DOUBLE, set by the host), else in float.
//
// Arguments: n, chunk, mass (every body's mass, or the factor on mass_of with
// PER_BODY_MASS), position (n,3), velocity (n,3), phi (n,), [mass_of (n,)
// only with PER_BODY_MASS], out (rows, NMOMENTS).
#ifdef ACC_DOUBLE
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#endif
#include "common.h"

#ifdef ACC_DOUBLE
typedef double acc;
#else
typedef float acc;
#endif
#define NMOMENTS 12

__kernel void nbody_moments(const uint n, const uint chunk, const real mass,
                            __global const real *position, __global const real *velocity,
                            __global const real *phi,
#ifdef PER_BODY_MASS
                            __global const real *mass_of,
#endif
                            __global acc *out) {
    const uint g = get_global_id(0);
    const uint lo = g * chunk;
    if (lo >= n && g != 0) return;
    const uint hi = min(lo + chunk, n);
    acc s[NMOMENTS];
    for (int k = 0; k < NMOMENTS; ++k) s[k] = 0;
    for (uint i = lo; i < hi; ++i) {
#ifdef PER_BODY_MASS
        const acc m = (acc)mass * (acc)mass_of[i];
#else
        const acc m = (acc)mass;
#endif
        const acc x = position[3 * i], y = position[3 * i + 1], z = position[3 * i + 2];
        const acc u = velocity[3 * i], v = velocity[3 * i + 1], w = velocity[3 * i + 2];
        s[0] += m * (u * u + v * v + w * w);
        s[1] += (acc)phi[i];
        s[2] += m * u;
        s[3] += m * v;
        s[4] += m * w;
        s[5] += m * (y * w - z * v);
        s[6] += m * (z * u - x * w);
        s[7] += m * (x * v - y * u);
        s[8] += m * x;
        s[9] += m * y;
        s[10] += m * z;
        s[11] += m;
    }
    for (int k = 0; k < NMOMENTS; ++k) out[NMOMENTS * g + k] = s[k];
}
