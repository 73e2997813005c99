// collide: keep every particle on the allowed side of each boundary (collide.h).
#include "particle_io.h"
#include "collide.h"

__kernel void collide(const uint n, const real dt, __constant real *P,
                      __global const real *restrict position_src, __global const real *restrict velocity_src,
                      __global real *restrict position_dst, __global real *restrict velocity_dst) {
    const uint i = get_global_id(0);
    if (i >= n) return;
    real3 x = LOAD3(position_src, i), v = LOAD3(velocity_src, i);
    collide_particle(&x, &v, P);
    STORE3(x, position_dst, i);
    STORE3(v, velocity_dst, i);
}
