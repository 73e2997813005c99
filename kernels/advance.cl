// advance: emit, integrate and collide fused into one pass, for scenes whose
// forces are all local. Each particle's state is read once and written once
// per step, which is what makes the step memory-bound at the triad's rate.
// The operations are those of emit.cl, integrate.cl and collide.cl in that
// order, so the fused and unfused plans give bit-identical results.
#include "particle_io.h"
#ifdef HAS_EMITTER
#include "emit.h"
#endif
#include "integrate.h"
#if N_PLANES > 0 || N_SPHERES > 0
#define HAS_BOUNDARIES
#include "collide.h"
#endif

__kernel void advance(const uint n, const real dt, __constant real *P SEED_ARGS,
                      __global const real *restrict position_src, __global const real *restrict velocity_src
                      CARRY_IN LIFE_IN,
                      __global real *restrict position_dst, __global real *restrict velocity_dst
                      CARRY_OUT LIFE_OUT) {
    const uint i = get_global_id(0);
    if (i >= n) return;
    real3 x = LOAD3(position_src, i), v = LOAD3(velocity_src, i), c = LOAD_CARRY(i);
#ifdef HAS_EMITTER
    real age = age_src[i], life = lifetime_src[i];
    uint births = births_src[i];
    emit_particle(i, &x, &v, &c, &age, &life, &births, P, (uint2)(seed_lo, seed_hi));
    if (IS_ALIVE(age, life, births))
#endif
        integrate_particle(&x, &v, &c, dt, P);
#ifdef HAS_BOUNDARIES
    collide_particle(&x, &v, P);
#endif
    STORE3(x, position_dst, i);
    STORE3(v, velocity_dst, i);
    STORE_CARRY(c, i);
#ifdef HAS_EMITTER
    age_dst[i] = age + dt;
    lifetime_dst[i] = life;
    births_dst[i] = births;
#endif
}
