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
    LANE_BLOCK_OR_RETURN(b, n);
    const vec3 x0 = vec3_load(position_src, b), v0 = vec3_load(velocity_src, b);
#ifdef RK_FIRST
    const vec3 xs = x0, vs = v0;
    vec3 sx = vec3_splat(R(0.0)), sv = sx;
#else
    const vec3 xs = vec3_load(stage_position_src, b), vs = vec3_load(stage_velocity_src, b);
    vec3 sx = vec3_load(sum_position_src, b), sv = vec3_load(sum_velocity_src, b);
#endif
    const vec3 as = vec3_add(vec3_load(acceleration, b), accel_full(xs, vs, P));
    sx = vec3_add(sx, vec3_scale((realv)weight, vs));
    sv = vec3_add(sv, vec3_scale((realv)weight, as));
#ifdef RK_LAST
    vec3 x = x0, c = LOAD_CARRY(b);
    drift_position(&x, &c, vec3_scale((realv)dt, sx));
    vec3_store(x, position_dst, b);
    vec3_store(vec3_add(v0, vec3_scale((realv)dt, sv)), velocity_dst, b);
    STORE_CARRY(c, b);
#else
    vec3_store(vec3_add(x0, vec3_scale((realv)(next_node * dt), vs)), stage_position_dst, b);
    vec3_store(vec3_add(v0, vec3_scale((realv)(next_node * dt), as)), stage_velocity_dst, b);
    vec3_store(sx, sum_position_dst, b);
    vec3_store(sv, sum_velocity_dst, b);
#endif
}
