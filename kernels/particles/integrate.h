// integrate.h: one time step of one particle under the local forces of forces.h.
//
// The integrator is chosen by defines from streamsim/integrators.py, whose
// coefficient tables arrive as initialiser lists:
//   INTEGRATOR_SPLITTING: stage s = kick(KICK[s] dt), then drift(DRIFT[s] dt);
//     a kick is drag_flow(tau/2), v += tau a(x), drag_flow(tau/2) (Strang), so a
//     symmetric table stays symmetric with drag present.
//   INTEGRATOR_RK: explicit Runge-Kutta, Butcher matrix on the subdiagonal only:
//     x_{s+1} = x0 + C[s+1] dt v_s, v_{s+1} = v0 + C[s+1] dt a_s;
//     x = x0 + dt sum B[s] v_s,     v = v0 + dt sum B[s] a_s.
// COMPENSATED adds the position update with Kahan summation (Kahan 1965),
// keeping the rounding error in the carry attribute c.
#ifndef STREAMSIM_INTEGRATE_H
#define STREAMSIM_INTEGRATE_H
#include "forces.h"

inline void drift_position(vec3 *x, vec3 *c, vec3 dx) {
#ifdef COMPENSATED
    vec3 y = vec3_sub(dx, *c);  // Kahan: y = increment minus the lost low part
    vec3 t = vec3_add(*x, y);
    *c = vec3_sub(vec3_sub(t, *x), y);
    *x = t;
#else
    *x = vec3_add(*x, dx);
#endif
}

#ifdef INTEGRATOR_SPLITTING
inline void kick_velocity(vec3 x, vec3 *v, real tau, int stage, __constant real *P) {
#ifdef HAS_DRAG
    *v = drag_flow(*v, R(0.5) * tau, stage, P);
#endif
    *v = vec3_add(*v, vec3_scale((realv)tau, accel_position(x, P)));
#ifdef HAS_DRAG
    *v = drag_flow(*v, R(0.5) * tau, stage, P);
#endif
}
#endif

inline void integrate_particle(vec3 *x, vec3 *v, vec3 *c, real dt, __constant real *P) {
#if defined(INTEGRATOR_SPLITTING)
    const real K[N_STAGES] = KICK_COEFS;
    const real D[N_STAGES] = DRIFT_COEFS;
    for (int s = 0; s < N_STAGES; ++s) {
        if (K[s] != R(0.0)) kick_velocity(*x, v, (real)K[s] * dt, s, P);
        if (D[s] != R(0.0)) drift_position(x, c, vec3_scale((realv)((real)D[s] * dt), *v));
    }
#elif defined(INTEGRATOR_RK)
    const real C[N_STAGES] = RK_NODES;
    const real B[N_STAGES] = RK_WEIGHTS;
    const vec3 x0 = *x, v0 = *v;
    vec3 xs = x0, vs = v0;
    vec3 sx = vec3_splat(R(0.0)), sv = sx;
    for (int s = 0; s < N_STAGES; ++s) {
        vec3 as = accel_full(xs, vs, P);
        sx = vec3_add(sx, vec3_scale((realv)B[s], vs));
        sv = vec3_add(sv, vec3_scale((realv)B[s], as));
        if (s + 1 < N_STAGES) {
            xs = vec3_add(x0, vec3_scale((realv)((real)C[s + 1] * dt), vs));
            vs = vec3_add(v0, vec3_scale((realv)((real)C[s + 1] * dt), as));
        }
    }
    drift_position(x, c, vec3_scale((realv)dt, sx));
    *v = vec3_add(v0, vec3_scale((realv)dt, sv));
#else
#error "no integrator selected"
#endif
}

// One step of the lanes whose 0/1 weight `alive` is 1; the others (unborn particles)
// stay put. All lanes are integrated and the alive ones kept (a select, bit for bit:
// an unborn lane's arithmetic never reaches the state).
inline void integrate_alive(vec3 *x, vec3 *v, vec3 *c, realv alive, real dt, __constant real *P) {
    vec3 x1 = *x, v1 = *v, c1 = *c;
    integrate_particle(&x1, &v1, &c1, dt, P);
    *x = VEC3_SELECT(alive > R(0.0), x1, *x);
    *v = VEC3_SELECT(alive > R(0.0), v1, *v);
    *c = VEC3_SELECT(alive > R(0.0), c1, *c);
}

#endif
