// emit: the emitter pass. Expired (or not yet born) particles are reborn at
// their own index; every other particle is copied through unchanged.
#include "particle_io.h"
#include "emit.h"

__kernel void emit(const uint n, const real dt, __constant real *P SEED_ARGS,
                   __global const real *restrict position_src, __global const real *restrict velocity_src
                   CARRY_IN LIFE_IN,
                   __global real *restrict position_dst, __global real *restrict velocity_dst
                   CARRY_OUT LIFE_OUT) {
    const uint i = get_global_id(0);
    if (i >= n) return;
    real3 x = LOAD3(position_src, i), v = LOAD3(velocity_src, i), c = LOAD_CARRY(i);
    real age = age_src[i], life = lifetime_src[i];
    uint births = births_src[i];
    emit_particle(i, &x, &v, &c, &age, &life, &births, P, (uint2)(seed_lo, seed_hi));
    STORE3(x, position_dst, i);
    STORE3(v, velocity_dst, i);
    STORE_CARRY(c, i);
    age_dst[i] = age;
    lifetime_dst[i] = life;
    births_dst[i] = births;
}
