// collide.h: boundaries. A penetrating particle is projected back onto the
// surface; if it moves into the surface its velocity is split into normal
// and tangential parts, v' = (1 - friction) v_t - restitution v_n.
// Planes (and boxes, which streamsim/params.py turns into six planes) come
// first, then spheres, in scene order.
#ifndef STREAMSIM_COLLIDE_H
#define STREAMSIM_COLLIDE_H
#include "common.h"

// Branch-free: a hit is a 0/1 weight h and the update is h * new + (1 - h) * old,
// exact for finite values (1 * a + 0 * b = a). The per-particle loop runs scalar on
// PoCL, where a data-dependent branch or select (a resting layer hits its floor in
// a random half of the particles) mispredicts; measured 2.6x slower than this.
inline real3 blend3(real h, real3 new_value, real3 old_value) {
    return h * new_value + (R(1.0) - h) * old_value;
}

inline void respond(real3 *v, real3 m, real hit, real restitution, real friction) {
    real vn = dot3(*v, m);
    real3 vt = *v - vn * m;
    real3 bounced = (R(1.0) - friction) * vt - (restitution * vn) * m;
    *v = blend3(hit * (real)(vn < R(0.0)), bounced, *v);
}

inline void collide_particle(real3 *x, real3 *v, __constant real *P) {
#if N_PLANES > 0
    for (int k = 0; k < N_PLANES; ++k) {        // P: point(3) normal(3) restitution friction
        const int o = P_PLANES + 8 * k;
        real3 n = PARAM3(P, o + 3);
        real d = dot3(*x - PARAM3(P, o), n);     // signed distance, < 0 inside the wall
        real hit = (real)(d < R(0.0));
        *x = blend3(hit, *x - d * n, *x);
        respond(v, n, hit, P[o + 6], P[o + 7]);
    }
#endif
#if N_SPHERES > 0
    for (int k = 0; k < N_SPHERES; ++k) {       // P: centre(3) radius side restitution friction pad
        const int o = P_SPHERES + 8 * k;
        real3 centre = PARAM3(P, o);
        real radius = P[o + 3], side = P[o + 4]; // side +1: keep outside; -1: keep inside
        real3 r = *x - centre;
        real dist = norm3(r);
        real hit = (real)(side * (radius - dist) > R(0.0));
        real3 m = dist > R(0.0) ? r / dist : (real3)(R(0.0), R(1.0), R(0.0));
        *x = blend3(hit, centre + radius * m, *x);
        respond(v, side * m, hit, P[o + 5], P[o + 6]);
    }
#endif
}

#endif
