// kick: v += tau (a_gather + a_local(x)), tau = coef * dt, with drag applied by its
// exact flow half before and half after (integrate.h's kick, for gather forces).
// The gathered acceleration (N-body, SPH) is a scratch buffer written by the
// gather pass at the current positions; local force terms (forces.h) are added here.
#include "particle_io.h"
#include "forces.h"

__kernel void kick(const uint n, const real dt, __constant real *P, const real coef, const int stage,
                   __global const real *restrict position_src, __global const real *restrict velocity_src,
                   __global const real *restrict acceleration,
                   __global real *restrict velocity_dst) {
    LANE_BLOCK_OR_RETURN(b, n);
    const real tau = coef * dt;
    vec3 x = vec3_load(position_src, b), v = vec3_load(velocity_src, b);
#ifdef HAS_DRAG
    v = drag_flow(v, R(0.5) * tau, stage, P);
#endif
    v = vec3_add(v, vec3_scale((realv)tau, vec3_add(vec3_load(acceleration, b), accel_position(x, P))));
#ifdef HAS_DRAG
    v = drag_flow(v, R(0.5) * tau, stage, P);
#endif
    vec3_store(v, velocity_dst, b);
}
