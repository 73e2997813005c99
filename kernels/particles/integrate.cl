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
    LANE_BLOCK_OR_RETURN(b, n);
    vec3 x = vec3_load(position_src, b), v = vec3_load(velocity_src, b), c = LOAD_CARRY(b);
#ifdef HAS_EMITTER
    const realv age = LANE_LOAD(realv, age_src, b);
    integrate_alive(&x, &v, &c, ALIVE_WEIGHT(age, LANE_LOAD(realv, lifetime_src, b),
                                             LANE_LOAD(uintv, births_src, b)), dt, P);
#else
    integrate_particle(&x, &v, &c, dt, P);
#endif
    vec3_store(x, position_dst, b);
    vec3_store(v, velocity_dst, b);
    STORE_CARRY(c, b);
#ifdef HAS_EMITTER
    LANE_STORE(realv, age + dt, age_dst, b);
#endif
}
