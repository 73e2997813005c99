// bench_gravity: the hand-written yardstick of `streamsim bench throughput`'s skip check.
//
// The minimal kernel for a gravity-only scene: one pass, one work-item per
// particle, v += dt g then x += dt v (symplectic Euler, the engine's default
// integrator) on packed (n, 3) arrays, ping-ponged like the engine's state.
// The engine's plan for the same scene compiles every other term out, so its
// `advance` kernel should run as fast as this one (the skip ratio, ~1) and
// give bit-identical results (the same operations in the same order; FP
// contraction is off in common.h). Loads and stores are component-wise
// (LOAD3/STORE3), as in the engine: PoCL does not inline vload3, and the call
// stops its loop vectorizer (common.h).
#include "common.h"

__kernel void bench_gravity(const uint n, const real dt, const real gx, const real gy,
                            const real gz,
                            __global const real *restrict position_src,
                            __global const real *restrict velocity_src,
                            __global real *restrict position_dst,
                            __global real *restrict velocity_dst) {
    const uint i = get_global_id(0);
    if (i >= n) return;
    real3 x = LOAD3(position_src, i), v = LOAD3(velocity_src, i);
    v = v + dt * (real3)(gx, gy, gz);
    x = x + dt * v;
    STORE3(x, position_dst, i);
    STORE3(v, velocity_dst, i);
}
