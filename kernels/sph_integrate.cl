// sph_integrate: symplectic Euler for the fluid, density update for the walls.
//
// Fluid (id < n_fluid), with a and drho/dt from sph_forces.cl at time n:
//   v' = v + dt a,   x' = x + dt v',   rho' = rho + dt drho/dt
// (kick then drift: first order, symplectic for the conservative part).
// Boundary particles keep x and v and take rho' = max(rho + dt drho/dt, rho0):
// the clamp is the Hughes & Graham (2010) correction, so a wall never pulls fluid.
// dt is read from a one-element buffer written by sph_timestep (no host round trip).
// A stream pass: reads src and scratch, writes dst at index i only.
#include "sph.h"

__kernel void sph_integrate(const uint n, const uint n_fluid, __constant real *P,
                            __global const real *restrict dt_buf,
                            __global const real *restrict position, __global const real *restrict velocity,
                            __global const real *restrict density, __global const uint *restrict id,
                            __global const real *restrict accel, __global const real *restrict drho,
                            __global real *restrict position_dst, __global real *restrict velocity_dst,
                            __global real *restrict density_dst) {
    const uint i = get_global_id(0);
    if (i >= n) return;
    const real dt = dt_buf[0];
    real3 x = LOAD3(position, i), v = LOAD3(velocity, i);
    real rho = density[i];
    if (id[i] < n_fluid) {
        v = v + dt * LOAD3(accel, i);
        x = x + dt * v;
        rho = rho + dt * drho[i];
    } else {
        rho = fmax(rho + dt * drho[i], SPH_RHO0);
    }
    STORE3(x, position_dst, i);
    STORE3(v, velocity_dst, i);
    density_dst[i] = rho;
}
