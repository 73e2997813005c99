// integrate: advance position and velocity by one step under the local forces
// (integrate.h). With an emitter, particles that are not alive stay put, and
// every particle's age grows by dt.
#include "particle_io.h"
#include "integrate.h"

__kernel void integrate(const uint n, const real dt, __constant real *P,
                        __global const real *restrict position_src, __global const real *restrict velocity_src
                        CARRY_IN LIFE_IN,
                        __global real *restrict position_dst, __global real *restrict velocity_dst
                        CARRY_OUT AGE_OUT) {
    const uint i = get_global_id(0);
    if (i >= n) return;
    real3 x = LOAD3(position_src, i), v = LOAD3(velocity_src, i), c = LOAD_CARRY(i);
#ifdef HAS_EMITTER
    real age = age_src[i];
    if (IS_ALIVE(age, lifetime_src[i], births_src[i]))
#endif
        integrate_particle(&x, &v, &c, dt, P);
    STORE3(x, position_dst, i);
    STORE3(v, velocity_dst, i);
    STORE_CARRY(c, i);
#ifdef HAS_EMITTER
    age_dst[i] = age + dt;
#endif
}
