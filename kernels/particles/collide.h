// collide.h: boundaries. A penetrating particle is projected back onto the
// surface; if it moves into the surface its velocity is split into normal
// and tangential parts, v' = (1 - friction) v_t - restitution v_n.
// Planes (and boxes, which streamsim/params.py turns into six planes) come
// first, then spheres, in scene order.
#ifndef STREAMSIM_COLLIDE_H
#define STREAMSIM_COLLIDE_H
#include "lanes.h"

// Branch-free per lane: a hit is a mask and the update a select (VEC3_SELECT: one
// blend instruction per component in lane code, a select on a GPU), the same choice
// numpy's reference makes with np.where. `depth` < 0 means the particle is inside the
// wall (NaN: no hit).
inline void respond(vec3 *v, vec3 m, realv depth, real restitution, real friction) {
    realv vn = vec3_dot(*v, m);
    vec3 vt = vec3_sub(*v, vec3_scale(vn, m));
    vec3 bounced = vec3_sub(vec3_scale((realv)(R(1.0) - friction), vt), vec3_scale(restitution * vn, m));
    *v = VEC3_SELECT((depth < R(0.0)) & (vn < R(0.0)), bounced, *v);  // moving into the wall
}

inline void collide_particle(vec3 *x, vec3 *v, __constant real *P) {
#if N_PLANES > 0
    for (int k = 0; k < N_PLANES; ++k) {        // P: point(3) normal(3) restitution friction
        const int o = P_PLANES + 8 * k;
        vec3 n = VEC3_PARAM(P, o + 3);
        realv d = vec3_dot(vec3_sub(*x, VEC3_PARAM(P, o)), n);  // signed distance, < 0 inside the wall
        *x = VEC3_SELECT(d < R(0.0), vec3_sub(*x, vec3_scale(d, n)), *x);
        respond(v, n, d, P[o + 6], P[o + 7]);
    }
#endif
#if N_SPHERES > 0
    for (int k = 0; k < N_SPHERES; ++k) {       // P: centre(3) radius side restitution friction pad
        const int o = P_SPHERES + 8 * k;
        vec3 centre = VEC3_PARAM(P, o);
        real radius = P[o + 3], side = P[o + 4]; // side +1: keep outside; -1: keep inside
        vec3 r = vec3_sub(*x, centre);
        realv dist = SQRTV(vec3_dot(r, r));
        realv depth = -(side * (radius - dist));  // < 0: on the wrong side
        vec3 m = VEC3_SELECT(dist > R(0.0), vec3_div(r, dist), vec3_make((realv)R(0.0), (realv)R(1.0), (realv)R(0.0)));
        *x = VEC3_SELECT(depth < R(0.0), vec3_add(centre, vec3_scale((realv)radius, m)), *x);
        respond(v, vec3_scale((realv)side, m), depth, P[o + 5], P[o + 6]);
    }
#endif
}

#endif
