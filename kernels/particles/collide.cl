// collide: keep every particle on the allowed side of each boundary (collide.h).
#include "particle_io.h"
#include "collide.h"

__kernel void collide(const uint n, const real dt, __constant real *P,
                      __global const real *restrict position_src, __global const real *restrict velocity_src,
                      __global real *restrict position_dst, __global real *restrict velocity_dst) {
    LANE_BLOCK_OR_RETURN(b, n);
    vec3 x = vec3_load(position_src, b), v = vec3_load(velocity_src, b);
    collide_particle(&x, &v, P);
    vec3_store(x, position_dst, b);
    vec3_store(v, velocity_dst, b);
}
