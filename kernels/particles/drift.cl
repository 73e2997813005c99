// drift: x += tau v, tau = coef * dt (Kahan-compensated with COMPENSATED), for gather forces.
#include "particle_io.h"
#include "integrate.h"

__kernel void drift(const uint n, const real dt, __constant real *P, const real coef,
                    __global const real *restrict position_src, __global const real *restrict velocity_src
                    CARRY_IN,
                    __global real *restrict position_dst CARRY_OUT) {
    LANE_BLOCK_OR_RETURN(b, n);
    vec3 x = vec3_load(position_src, b), c = LOAD_CARRY(b);
    drift_position(&x, &c, vec3_scale((realv)(coef * dt), vec3_load(velocity_src, b)));
    vec3_store(x, position_dst, b);
    STORE_CARRY(c, b);
}
