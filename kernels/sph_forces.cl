// sph_forces: continuity, pressure, artificial viscosity and gravity, one gather.
//
// For each particle i, over neighbours j within 2h (grid.h), with
// grad_i W_ij = F_ij r_ij (sph.h), v_ij = v_i - v_j:
//   drho_i/dt = sum_j m v_ij . grad_i W_ij                          (Monaghan 1992, eq. 3.9)
//   dv_i/dt   = -sum_j m (p_i/rho_i^2 + p_j/rho_j^2 + Pi_ij) grad_i W_ij + g   (eq. 3.3)
//   Pi_ij     = -alpha c0 mu_ij / rhobar_ij  if v_ij . r_ij < 0, else 0
//   mu_ij     = h v_ij . r_ij / (r_ij^2 + 0.01 h^2)                 (Monaghan 1992, eq. 4.1-4.2)
// with p from the Tait EOS. Boundary particles (id >= n_fluid, dynamic boundary
// particles, Crespo et al. 2007) only get drho/dt: they do not move.
// Also writes each particle's time-step limit (Monaghan & Kos 1999, eq. 16-17):
//   min(CFL h / (c0 + max_j mu_ij),  CFORCE sqrt(h / |a_i|))
// (mu over approaching pairs, where mu_ij is defined), reduced by sph_timestep.cl;
// a non-finite acceleration gives limit 0, which the host reports.
// A gather: reads state at src and writes three scratch buffers at index i only.
#include "grid.h"
#include "sph.h"

__kernel void sph_forces(const uint n, const uint n_fluid, __constant real *P, GRID_ARGS,
                         __global const real *restrict position, __global const real *restrict velocity,
                         __global const real *restrict density, __global const uint *restrict id,
                         __global real *restrict accel, __global real *restrict drho_out,
                         __global real *restrict dt_limit) {
    const uint i = get_global_id(0);
    if (i >= n) return;
    const real3 pi3 = LOAD3(position, i);
    const vec_t xi = LOADV(position, i), vi = LOADV(velocity, i);
    const real rhoi = density[i];
    const bool fluid = id[i] < n_fluid;
    const real pterm_i = tait_pressure(rhoi, P) / (rhoi * rhoi);
    const real one_half = (real)0.5;
    vec_t a = (vec_t)(0);
    real drho = 0, mu_max = 0;
    const int3 c = GRID_CELL(pi3);
    GRID_FOR_EACH_CANDIDATE(c, j) {
        const vec_t rij = xi - LOADV(position, j);
        const real r2 = dot(rij, rij);
        if (r2 >= SPH_SUPPORT2) continue;
        const real f = wendland_gradf(sqrt(r2) * SPH_INV_H, P);
        const real vr = dot(vi - LOADV(velocity, j), rij);
        drho += f * vr;
        if (fluid) {
            const real rhoj = density[j];
            real coef = pterm_i + tait_pressure(rhoj, P) / (rhoj * rhoj);
            if (vr < 0) {
                const real mu = SPH_H * vr / (r2 + SPH_ETA2);
                coef -= SPH_ALPHA * SPH_C0 * mu / (one_half * (rhoi + rhoj));
                mu_max = fmax(mu_max, -mu);
            }
            a -= (coef * f) * rij;
        }
    }
    real limit = SPH_CFL * SPH_H / (SPH_C0 + mu_max);
    if (fluid) {
        a = SPH_MASS * a + GRAVITY;
        const real amag = length(a);
        if (amag > 0) limit = fmin(limit, SPH_CFORCE * sqrt(SPH_H / amag));
        if (!isfinite(amag)) limit = 0;
    } else {
        a = (vec_t)(0);
    }
    drho = SPH_MASS * drho;
    if (!isfinite(drho)) limit = 0;
    STOREV(a, accel, i);
    drho_out[i] = drho;
    dt_limit[i] = limit;
}
