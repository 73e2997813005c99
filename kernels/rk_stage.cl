// rk_stage: one stage of an explicit Runge-Kutta step with a gathered
// acceleration, the same recurrence as integrate.h's INTEGRATOR_RK:
//   a_s = a_gather(x_s) + a_local(x_s, v_s)
//   Sx += B v_s,  Sv += B a_s
//   not last: x_{s+1} = x0 + C dt v_s,  v_{s+1} = v0 + C dt a_s   (stage_* outputs)
//   last:     x = x0 + dt Sx,  v = v0 + dt Sv                      (position/velocity outputs)
// RK_FIRST: the stage point is (x0, v0) itself and the sums start at 0, so the
// stage_* and sum_* inputs are absent.
#include "particle_io.h"
#include "integrate.h"

__kernel void rk_stage(const uint n, const real dt, __constant real *P, const real weight,
                       const real next_node,
                       __global const real *restrict position_src, __global const real *restrict velocity_src
                       CARRY_IN
#ifndef RK_FIRST
                       , __global const real *restrict stage_position_src,
                       __global const real *restrict stage_velocity_src,
                       __global const real *restrict sum_position_src,
                       __global const real *restrict sum_velocity_src
#endif
                       , __global const real *restrict acceleration
#ifdef RK_LAST
                       , __global real *restrict position_dst, __global real *restrict velocity_dst
                       CARRY_OUT
#else
                       , __global real *restrict stage_position_dst,
                       __global real *restrict stage_velocity_dst,
                       __global real *restrict sum_position_dst,
                       __global real *restrict sum_velocity_dst
#endif
                       ) {
    const uint i = get_global_id(0);
    if (i >= n) return;
    const real3 x0 = LOAD3(position_src, i), v0 = LOAD3(velocity_src, i);
#ifdef RK_FIRST
    const real3 xs = x0, vs = v0;
    real3 sx = (real3)(R(0.0), R(0.0), R(0.0)), sv = sx;
#else
    const real3 xs = LOAD3(stage_position_src, i), vs = LOAD3(stage_velocity_src, i);
    real3 sx = LOAD3(sum_position_src, i), sv = LOAD3(sum_velocity_src, i);
#endif
    const real3 as = LOAD3(acceleration, i) + accel_full(xs, vs, P);
    sx += weight * vs;
    sv += weight * as;
#ifdef RK_LAST
    real3 x = x0, c = LOAD_CARRY(i);
    drift_position(&x, &c, dt * sx);
    STORE3(x, position_dst, i);
    STORE3(v0 + dt * sv, velocity_dst, i);
    STORE_CARRY(c, i);
#else
    STORE3(x0 + (next_node * dt) * vs, stage_position_dst, i);
    STORE3(v0 + (next_node * dt) * as, stage_velocity_dst, i);
    STORE3(sx, sum_position_dst, i);
    STORE3(sv, sum_velocity_dst, i);
#endif
}
