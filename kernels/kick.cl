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
    const uint i = get_global_id(0);
    if (i >= n) return;
    const real tau = coef * dt;
    real3 x = LOAD3(position_src, i), v = LOAD3(velocity_src, i);
#ifdef HAS_DRAG
    v = drag_flow(v, R(0.5) * tau, stage, P);
#endif
    v = v + tau * (LOAD3(acceleration, i) + accel_position(x, P));
#ifdef HAS_DRAG
    v = drag_flow(v, R(0.5) * tau, stage, P);
#endif
    STORE3(v, velocity_dst, i);
}
