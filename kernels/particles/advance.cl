// advance: emit, integrate and collide fused into one pass, for scenes whose
// forces are all local. Each particle's state is read once and written once
// per step, which is what makes the step memory-bound at the triad's rate.
// The operations are those of emit.cl, integrate.cl and collide.cl in that
// order, so the fused and unfused plans give bit-identical results. Each work-item
// advances LANES particles (lanes.h).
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
    LANE_BLOCK_OR_RETURN(b, n);
    vec3 x = vec3_load(position_src, b), v = vec3_load(velocity_src, b), c = LOAD_CARRY(b);
#ifdef HAS_EMITTER
    realv age = LANE_LOAD(realv, age_src, b), life = LANE_LOAD(realv, lifetime_src, b);
    uintv births = LANE_LOAD(uintv, births_src, b);
    emit_particle(LANE_IDS(LANES * b), &x, &v, &c, &age, &life, &births, P, (uint2)(seed_lo, seed_hi));
    integrate_alive(&x, &v, &c, ALIVE_WEIGHT(age, life, births), dt, P);
#else
    integrate_particle(&x, &v, &c, dt, P);
#endif
#ifdef HAS_BOUNDARIES
    collide_particle(&x, &v, P);
#endif
    vec3_store(x, position_dst, b);
    vec3_store(v, velocity_dst, b);
    STORE_CARRY(c, b);
#ifdef HAS_EMITTER
    LANE_STORE(realv, age + dt, age_dst, b);
    LANE_STORE(realv, life, lifetime_dst, b);
    LANE_STORE(uintv, births, births_dst, b);
#endif
}
