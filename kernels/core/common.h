// common.h: the precision switch and small helpers shared by every pass.
//
// REAL is float or double (set by streamsim/build.py). Vector attributes are
// packed (N,3) arrays of REAL, read with LOAD3 and written with STORE3 by the
// one-particle passes (the per-particle passes use lanes.h's vec3 instead).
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
#else
typedef float3 real3;
#endif

// Component-wise rather than vload3/vstore3: PoCL does not inline its vload3,
// and the call stops its loop vectorizer (POCL_VECTORIZER_REMARKS=1 shows
// "call instruction cannot be vectorized"); plain loads vectorize.
#define LOAD3(buf, i) ((real3)((buf)[3 * (size_t)(i)], (buf)[3 * (size_t)(i) + 1], (buf)[3 * (size_t)(i) + 2]))
#define STORE3(v, buf, i) do { real3 v_ = (v); size_t k_ = 3 * (size_t)(i); \
    (buf)[k_] = v_.x; (buf)[k_ + 1] = v_.y; (buf)[k_ + 2] = v_.z; } while (0)

#ifdef REAL_IS_DOUBLE
#define R(x) (x)
#else
#define R(x) (x##f)
#endif
#define TWO_PI R(6.283185307179586)

// sqrt and floor as compiler intrinsics where the compiler is clang (PoCL): PoCL's
// library sqrt/floor are calls it never inlines, and a call in a per-particle kernel
// stops the work-item loop from vectorizing. The intrinsics are the IEEE operations
// (sqrt correctly rounded), so results do not change.
#if defined(__clang__)
#ifdef REAL_IS_DOUBLE
#define SQRT(x) __builtin_sqrt(x)
#define FLOOR(x) __builtin_floor(x)
#else
#define SQRT(x) __builtin_sqrtf(x)
#define FLOOR(x) __builtin_floorf(x)
#endif
#else
#define SQRT(x) sqrt(x)
#define FLOOR(x) floor(x)
#endif
// PoCL compiles with -Dinline= (inlining is the optimizer's choice); a helper on every
// particle's path whose call would spill the lane state is forced inline.
#if defined(__clang__)
#define ALWAYS_INLINE inline __attribute__((always_inline))
#else
#define ALWAYS_INLINE inline
#endif
#endif
