// particle_io.h: the kernel parameters of the per-particle state, in the one
// order streamsim/passes/local.py passes them (position, velocity, carry,
// age, lifetime, births), the same lists as call arguments (*_ARGS: for a
// helper that takes the buffers), and load/store helpers. Attributes a scene
// does not use are not parameters at all.
#ifndef STREAMSIM_PARTICLE_IO_H
#define STREAMSIM_PARTICLE_IO_H
#include "lanes.h"

#ifdef COMPENSATED
#define CARRY_IN , __global const real *restrict carry_src
#define CARRY_OUT , __global real *restrict carry_dst
#define CARRY_IN_ARGS , carry_src
#define CARRY_OUT_ARGS , carry_dst
#define LOAD_CARRY(b) vec3_load(carry_src, b)
#define STORE_CARRY(c, b) vec3_store(c, carry_dst, b)
#else
#define CARRY_IN
#define CARRY_OUT
#define CARRY_IN_ARGS
#define CARRY_OUT_ARGS
#define LOAD_CARRY(b) vec3_splat(R(0.0))
#define STORE_CARRY(c, b)
#endif

#ifdef HAS_EMITTER
#define SEED_ARGS , const uint seed_lo, const uint seed_hi
#define LIFE_IN , __global const real *restrict age_src, __global const real *restrict lifetime_src, \
                  __global const uint *restrict births_src
#define AGE_OUT , __global real *restrict age_dst
#define LIFE_OUT AGE_OUT, __global real *restrict lifetime_dst, __global uint *restrict births_dst
#define LIFE_IN_ARGS , age_src, lifetime_src, births_src
#define LIFE_OUT_ARGS , age_dst, lifetime_dst, births_dst
// alive: born at least once and younger than its lifetime, as a 0/1 weight per lane
#define ALIVE_WEIGHT(age, life, births) (WEIGHT((births) > 0u) * WEIGHT((age) < (life)))
#else
#define SEED_ARGS
#define LIFE_IN
#define AGE_OUT
#define LIFE_OUT
#define LIFE_IN_ARGS
#define LIFE_OUT_ARGS
#endif

#endif
