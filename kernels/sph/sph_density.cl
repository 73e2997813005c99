// sph_density: density by kernel summation, rho_i = sum_j m W_ij (Monaghan 1992, eq. 2.7).
//
// The scheme integrates density with the continuity equation (sph_forces.cl);
// this pass is the summation used to check partition of unity on a lattice and,
// with SHEPARD, the periodic density re-initialisation of Colagrossi & Landrini
// (2003, J. Comput. Phys. 191, 448, eq. 27): rho_i = sum_j m W_ij / sum_j (m/rho_j) W_ij,
// applied to fluid particles only (boundary particles keep their density).
// A gather: reads position/density at src, writes density at dst, own index only.
#include "grid.h"
#include "sph.h"

__kernel void sph_density(const uint n, const uint n_fluid, __constant real *P, GRID_ARGS,
                          __global const real *restrict position, __global const real *restrict density,
                          __global const uint *restrict id, __global real *restrict density_out) {
    const uint i = get_global_id(0);
    if (i >= n) return;
    const real3 pi3 = LOAD3(position, i);
    const vec_t xi = LOADV(position, i);
    const int3 c = GRID_CELL(pi3);
    real sum_w = 0;
#ifdef SHEPARD
    real sum_v = 0;
#endif
    GRID_FOR_EACH_CANDIDATE(c, j) {
        const vec_t rij = xi - LOADV(position, j);
        const real r2 = VEC_DOT(rij, rij);
        if (r2 >= SPH_SUPPORT2) continue;
        const real w = wendland_w(SQRT(r2) * SPH_INV_H, P);
        sum_w += w;
#ifdef SHEPARD
        sum_v += w / density[j];
#endif
    }
#ifdef SHEPARD
    density_out[i] = id[i] < n_fluid ? sum_w / sum_v : density[i];
#else
    density_out[i] = SPH_MASS * sum_w;
#endif
}
