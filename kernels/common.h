// common.h: the precision switch and small vector helpers shared by every pass.
//
// REAL is float or double (set by streamsim/build.py). Vector attributes are
// packed (N,3) arrays of REAL, read with vload3 and written with vstore3.
// FP contraction is off so that float results are what numpy computes with
// the same operation order (no silent FMA), which the reference tests rely on.
#ifndef STREAMSIM_COMMON_H
#define STREAMSIM_COMMON_H

#ifdef REAL_IS_DOUBLE
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#endif
#pragma OPENCL FP_CONTRACT OFF

typedef REAL real;
#ifdef REAL_IS_DOUBLE
typedef double3 real3;
typedef double4 real4;
#else
typedef float3 real3;
typedef float4 real4;
#endif

#define LOAD3(buf, i) vload3((i), (buf))
#define STORE3(v, buf, i) vstore3((v), (i), (buf))

#ifdef REAL_IS_DOUBLE
#define R(x) (x)
#else
#define R(x) (x##f)
#endif
#define TWO_PI R(6.283185307179586)

// Dot product in a fixed order (x, then y, then z), so numpy can repeat it
// op for op; the builtin dot() may reorder or fuse.
inline real dot3(real3 a, real3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline real norm3(real3 a) { return sqrt(dot3(a, a)); }
inline real3 cross3(real3 a, real3 b) {
    return (real3)(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x);
}
// Read three consecutive parameters P[k], P[k+1], P[k+2] as a vector.
#define PARAM3(P, k) ((real3)((P)[(k)], (P)[(k) + 1], (P)[(k) + 2]))

#endif
