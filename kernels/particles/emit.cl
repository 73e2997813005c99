// emit: the emitter pass. Expired (or not yet born) particles are reborn at
// their own index; every other particle is copied through unchanged.
#include "particle_io.h"
#include "emit.h"

__kernel void emit(const uint n, const real dt, __constant real *P SEED_ARGS,
                   __global const real *restrict position_src, __global const real *restrict velocity_src
                   CARRY_IN LIFE_IN,
                   __global real *restrict position_dst, __global real *restrict velocity_dst
                   CARRY_OUT LIFE_OUT) {
    LANE_BLOCK_OR_RETURN(b, n);
    vec3 x = vec3_load(position_src, b), v = vec3_load(velocity_src, b), c = LOAD_CARRY(b);
    realv age = LANE_LOAD(realv, age_src, b), life = LANE_LOAD(realv, lifetime_src, b);
    uintv births = LANE_LOAD(uintv, births_src, b);
    emit_particle(LANE_IDS(LANES * b), &x, &v, &c, &age, &life, &births, P, (uint2)(seed_lo, seed_hi));
    vec3_store(x, position_dst, b);
    vec3_store(v, velocity_dst, b);
    STORE_CARRY(c, b);
    LANE_STORE(realv, age, age_dst, b);
    LANE_STORE(realv, life, lifetime_dst, b);
    LANE_STORE(uintv, births, births_dst, b);
}
