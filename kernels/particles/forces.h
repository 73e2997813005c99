// forces.h: the per-particle force terms, each compiled in only when a scene uses it.
//
// Parameters come from the __constant array P, laid out by
// streamsim/params.py (offsets P_* are -D defines). Position-dependent terms
// form accel_position(); drag, the only velocity-dependent term, has an
// exact flow (drag_flow) that splitting integrators apply around each kick.
#ifndef STREAMSIM_FORCES_H
#define STREAMSIM_FORCES_H
#include "lanes.h"

inline vec3 accel_position(vec3 x, __constant real *P) {
    vec3 a = vec3_splat(R(0.0));
#ifdef HAS_GRAVITY
    a = vec3_add(a, VEC3_PARAM(P, P_GRAVITY));                   // a = g
#endif
#ifdef HAS_SPRING
    a = vec3_sub(a, vec3_scale(P[P_SPRING + 3], vec3_sub(x, VEC3_PARAM(P, P_SPRING))));  // a -= k (x - anchor)
#endif
#if N_ATTRACTORS > 0
    for (int k = 0; k < N_ATTRACTORS; ++k) {                     // a += GM d / (|d|^2 + eps^2)^(3/2)
        const int o = P_ATTRACTORS + 5 * k;
        vec3 d = vec3_sub(VEC3_PARAM(P, o), x);
        realv r2 = vec3_dot(d, d) + P[o + 4];
        a = vec3_add(a, vec3_scale(P[o + 3] / (r2 * SQRTV(r2)), d));
    }
#endif
#if N_VORTICES > 0
    for (int k = 0; k < N_VORTICES; ++k) {                       // a += s (axis x r_perp) / (|r_perp|^2 + core^2)
        const int o = P_VORTICES + 8 * k;
        vec3 axis = VEC3_PARAM(P, o);
        vec3 r = vec3_sub(x, VEC3_PARAM(P, o + 3));
        vec3 r_perp = vec3_sub(r, vec3_scale(vec3_dot(r, axis), axis));
        a = vec3_add(a, vec3_scale(P[o + 6] / (vec3_dot(r_perp, r_perp) + P[o + 7]), vec3_cross(axis, r_perp)));
    }
#endif
    return a;
}

#if defined(HAS_LINEAR_DRAG) || defined(HAS_QUADRATIC_DRAG)
#define HAS_DRAG
#endif

#if defined(HAS_DRAG) && defined(INTEGRATOR_SPLITTING)
// Exact solution over time tau of dv/dt = -k1 v - k2 |v| v (direction fixed,
// speed s obeys the Bernoulli equation s' = -k1 s - k2 s^2):
//   s(tau) = k1 s e / (k1 + k2 s (1 - e)),  e = exp(-k1 tau), 1 - e = -expm1(-k1 tau)
//   (expm1 keeps 1 - e accurate when k1 tau is small);
// with k1 = 0 it is s / (1 + k2 s tau), with k2 = 0 it is s e.
// With linear drag, e and 1 - e depend only on tau, so streamsim/params.py
// precomputes them (in float64) for each kick of the integrator's table:
// P[P_DRAG_DECAY + 2 s] = e, P[P_DRAG_DECAY + 2 s + 1] = 1 - e for tau = K[s] dt / 2.
// That keeps exp() (a call PoCL does not vectorize) out of the per-particle loop.
inline vec3 drag_flow(vec3 v, real tau, int stage, __constant real *P) {
#if defined(HAS_LINEAR_DRAG) && defined(HAS_QUADRATIC_DRAG)
    real k1 = P[P_LINEAR_DRAG], k2 = P[P_QUADRATIC_DRAG];
    real e = P[P_DRAG_DECAY + 2 * stage], one_minus_e = P[P_DRAG_DECAY + 2 * stage + 1];
    return vec3_scale(k1 * e / (k1 + k2 * SQRTV(vec3_dot(v, v)) * one_minus_e), v);
#elif defined(HAS_LINEAR_DRAG)
    return vec3_scale((realv)P[P_DRAG_DECAY + 2 * stage], v);
#else
    return vec3_scale(R(1.0) / (R(1.0) + P[P_QUADRATIC_DRAG] * SQRTV(vec3_dot(v, v)) * tau), v);
#endif
}
#endif

// Full acceleration a(x, v), for Runge-Kutta methods.
inline vec3 accel_full(vec3 x, vec3 v, __constant real *P) {
    vec3 a = accel_position(x, P);
#ifdef HAS_LINEAR_DRAG
    a = vec3_sub(a, vec3_scale((realv)P[P_LINEAR_DRAG], v));
#endif
#ifdef HAS_QUADRATIC_DRAG
    a = vec3_sub(a, vec3_scale(P[P_QUADRATIC_DRAG] * SQRTV(vec3_dot(v, v)), v));
#endif
    return a;
}

#endif
