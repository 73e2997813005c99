// drift: x += tau v, tau = coef * dt (Kahan-compensated with COMPENSATED), for gather forces.
#include "particle_io.h"
#include "integrate.h"

__kernel void drift(const uint n, const real dt, __constant real *P, const real coef,
                    __global const real *restrict position_src, __global const real *restrict velocity_src
                    CARRY_IN,
                    __global real *restrict position_dst CARRY_OUT) {
    const uint i = get_global_id(0);
    if (i >= n) return;
    real3 x = LOAD3(position_src, i), c = LOAD_CARRY(i);
    drift_position(&x, &c, (coef * dt) * LOAD3(velocity_src, i));
    STORE3(x, position_dst, i);
    STORE_CARRY(c, i);
}
