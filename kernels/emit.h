// emit.h: rebirth. A particle whose age has reached its lifetime (or an
// unborn one, lifetime 0, whose age has reached 0) is born again at the
// same index: position from the emitter shape, velocity in a cone, a new
// lifetime. Draws are Philox(counter = (id, births, block, 0), key = seed).
// Emitter parameters (laid out by streamsim/params.py, bases precomputed):
//   P_EMITTER + 0: centre(3)  3: t1(3)  6: t2(3)  9: radius  10: size(3)
//   13: direction(3)  16: d1(3)  19: d2(3)  22: cos(half angle)
//   23: speed min  24: speed max  25: lifetime min  26: lifetime max
#ifndef STREAMSIM_EMIT_H
#define STREAMSIM_EMIT_H
#include "common.h"
#include "rng.h"

inline void emit_particle(uint id, real3 *x, real3 *v, real3 *c, real *age, real *life, uint *births,
                          __constant real *P, uint2 key) {
    if (!(*age >= *life)) return;
    const int o = P_EMITTER;
    uint4 r0 = philox4x32_10((uint4)(id, *births, 0u, 0u), key);
    uint4 r1 = philox4x32_10((uint4)(id, *births, 1u, 0u), key);
    real u0 = uniform24(r0.x), u1 = uniform24(r0.y), u2 = uniform24(r0.z), u3 = uniform24(r0.w);
    real u4 = uniform24(r1.x), u5 = uniform24(r1.y), u6 = uniform24(r1.z);
    real3 centre = PARAM3(P, o);
#if defined(EMIT_POINT)
    *x = centre;
#elif defined(EMIT_DISC)
    real rad = P[o + 9] * SQRT(u0), ca, sa;               // uniform over the disc area
    sincos_turns(u1, &ca, &sa);
    *x = centre + (rad * ca) * PARAM3(P, o + 3) + (rad * sa) * PARAM3(P, o + 6);
#elif defined(EMIT_BOX)
    *x = centre + (real3)(u0 - R(0.5), u1 - R(0.5), u2 - R(0.5)) * PARAM3(P, o + 10);
#elif defined(EMIT_SPHERE)
    real z = R(1.0) - R(2.0) * u0, s = SQRT(MAX0(R(1.0) - z * z)), cp, sp;
    sincos_turns(u1, &cp, &sp);
    *x = centre + P[o + 9] * (real3)(s * cp, s * sp, z);  // uniform on the shell
#else
#error "no emitter shape"
#endif
    // direction uniform over the cone's solid angle: cos(theta) uniform in [cos(alpha), 1]
    real cos_t = R(1.0) - u3 * (R(1.0) - P[o + 22]);
    real sin_t = SQRT(MAX0(R(1.0) - cos_t * cos_t));
    real cv, sv;
    sincos_turns(u4, &cv, &sv);
    real3 dir = cos_t * PARAM3(P, o + 13)
              + (sin_t * cv) * PARAM3(P, o + 16) + (sin_t * sv) * PARAM3(P, o + 19);
    *v = (P[o + 23] + (P[o + 24] - P[o + 23]) * u5) * dir;
    *life = P[o + 25] + (P[o + 26] - P[o + 25]) * u6;
    *age = R(0.0);
    *births = *births + 1u;
    *c = (real3)(R(0.0), R(0.0), R(0.0));
}

#endif
