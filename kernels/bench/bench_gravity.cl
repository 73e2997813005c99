// bench_gravity: the hand-written yardstick of `streamsim bench throughput`'s skip check.
//
// The minimal kernel for a gravity-only scene: one pass, v += dt g then
// x += dt v (symplectic Euler, the engine's default integrator) on packed
// (n, 3) arrays, ping-ponged like the engine's state, LANES particles per
// work-item with the same loads and stores as the engine (lanes.h; the host
// launches n / LANES work-items and needs n a multiple of LANES). The engine's
// plan for the same scene compiles every other term out, so its `advance`
// kernel should run as fast as this one (the skip ratio, ~1) and give
// bit-identical results (the same operations in the same order; FP
// contraction is off in common.h).
#include "lanes.h"

__kernel void bench_gravity(const uint n, const real dt, const real gx, const real gy,
                            const real gz,
                            __global const real *restrict position_src,
                            __global const real *restrict velocity_src,
                            __global real *restrict position_dst,
                            __global real *restrict velocity_dst) {
    LANE_BLOCK_OR_RETURN(b, n);
    vec3 x = vec3_load(position_src, b), v = vec3_load(velocity_src, b);
    v = vec3_add(v, vec3_scale((realv)dt, vec3_make((realv)gx, (realv)gy, (realv)gz)));
    x = vec3_add(x, vec3_scale((realv)dt, v));
    vec3_store(x, position_dst, b);
    vec3_store(v, velocity_dst, b);
}
