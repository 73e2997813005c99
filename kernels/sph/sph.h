// sph.h: the SPH kernel function, its gradient and the Tait equation of state.
//
// Kernel: Wendland C2 (Wendland 1995; normalisation from Dehnen & Aly 2012,
// MNRAS 425, 1068, Table 1), with smoothing length h and compact support 2h.
// With q = r/h and t = 1 - q/2:
//     W(r)      = sigma_d / h^d * t^4 (1 + 2q),          q in [0, 2)
//     sigma_2   = 7 / (4 pi),    sigma_3 = 21 / (16 pi)
// (Dehnen & Aly write C/H^d (1-r/H)^4 (1+4r/H) with H = 2h, C = 7/pi, 21/(2pi):
// the same function.) Its gradient has no 1/r:
//     grad_i W_ij = F(q) r_ij,   F(q) = -5 sigma_d / h^(d+2) * t^3
// so the self-pair (r_ij = 0) contributes exactly zero and needs no test.
//
// Tait EOS (Monaghan 1994, J. Comput. Phys. 110, 399, eq. 3.1; Batchelor 1967):
//     p = B ((rho/rho0)^gamma - 1),   B = c0^2 rho0 / gamma.
// gamma is the integer TAIT_GAMMA (7), raised by repeated squaring (no pow():
// exact op sequence, the same scalar and vectorised, mirrored by the reference).
//
// P is the parameter table built by streamsim/sph/config.py (SPHParameters.table);
// the index list below is checked against the Python list by tests/test_sph.py.
#ifndef STREAMSIM_SPH_H
#define STREAMSIM_SPH_H

#include "common.h"

#define SPH_H        P[0]   // smoothing length h [m]
#define SPH_INV_H    P[1]   // 1/h [1/m]
#define SPH_SUPPORT2 P[2]   // (2h)^2 [m^2]
#define SPH_W0       P[3]   // sigma_d / h^d [1/m^d]
#define SPH_GRADF    P[4]   // -5 sigma_d / h^(d+2) [1/m^(d+2)]
#define SPH_MASS     P[5]   // particle mass [kg] (2D: kg/m)
#define SPH_RHO0     P[6]   // rest density [kg/m^d]
#define SPH_INV_RHO0 P[7]   // 1/rho0
#define SPH_B        P[8]   // Tait stiffness B = c0^2 rho0 / gamma [Pa]
#define SPH_C0       P[9]   // numerical sound speed [m/s]
#define SPH_ALPHA    P[10]  // artificial viscosity alpha [-]
#define SPH_ETA2     P[11]  // 0.01 h^2 [m^2]
#define SPH_GX       P[12]  // gravity [m/s^2]
#define SPH_GY       P[13]
#define SPH_GZ       P[14]
#define SPH_CFL      P[15]  // Courant factor of the CFL/viscous condition [-]
#define SPH_CFORCE   P[16]  // factor of the force condition [-]
#define SPH_NPARAMS  17

#if SPH_DIM == 2
#ifdef REAL_IS_DOUBLE
typedef double2 vec_t;
#else
typedef float2 vec_t;
#endif
// Positions and velocities are packed (n,3) with z = 0: read only x, y.
// Component-wise, not vload/vstore: those are out-of-line calls in PoCL.
#define LOADV(buf, i) ((vec_t)((buf)[3 * (size_t)(i)], (buf)[3 * (size_t)(i) + 1]))
#define STOREV(v, buf, i) do { vec_t v_ = (v); size_t k_ = 3 * (size_t)(i); \
    (buf)[k_] = v_.x; (buf)[k_ + 1] = v_.y; (buf)[k_ + 2] = (real)0; } while (0)
#define GRAVITY ((vec_t)(SPH_GX, SPH_GY))
#else
typedef real3 vec_t;
#define LOADV(buf, i) LOAD3(buf, i)
#define STOREV(v, buf, i) STORE3(v, buf, i)
#define GRAVITY ((vec_t)(SPH_GX, SPH_GY, SPH_GZ))
#endif
// finite: x - x is 0 for finite x, NaN for Inf and NaN (isfinite() is a call in PoCL)
#define SPH_ISFINITE(x) ((x) - (x) == (real)0)
#if SPH_DIM == 2
#define VEC_DOT(a, b) ((a).x * (b).x + (a).y * (b).y)
#else
#define VEC_DOT(a, b) ((a).x * (b).x + (a).y * (b).y + (a).z * (b).z)
#endif

// W(q), q = r/h < 2.
inline real wendland_w(const real q, __constant real *P) {
    const real t = (real)1 - (real)0.5 * q;
    const real t2 = t * t;
    return SPH_W0 * (t2 * t2) * ((real)1 + (real)2 * q);
}

// F(q) with grad_i W_ij = F(q) r_ij, q = r/h < 2.
inline real wendland_gradf(const real q, __constant real *P) {
    const real t = (real)1 - (real)0.5 * q;
    return SPH_GRADF * (t * t * t);
}

// x^TAIT_GAMMA by repeated squaring (unrolled: TAIT_GAMMA is a constant).
inline real tait_power(const real x) {
    real result = (real)1, base = x;
    for (uint e = TAIT_GAMMA; e != 0; e >>= 1) {
        if (e & 1u) result = result * base;
        base = base * base;
    }
    return result;
}

inline real tait_pressure(const real rho, __constant real *P) {
    return SPH_B * (tait_power(rho * SPH_INV_RHO0) - (real)1);
}

#endif
