// lanes.h: LANES particles per work-item, for the per-particle passes.
//
// A work-item of a per-particle pass handles the LANES consecutive particles
// i0 = LANES * get_global_id(0) ... i0 + LANES - 1, with every per-particle
// value a vector of LANES lanes (realv = float16, double8, ...) and every
// uniform (P[k], dt) a scalar that OpenCL C broadcasts. LANES = 1 is the
// classic one-particle work-item of the stream model (GPUs); LANES > 1 is how
// a CPU device gets SIMD code: PoCL's work-item-loop vectorizer refuses these
// kernels (3-component vectors, FP_CONTRACT OFF, branches), while explicit
// vectors compile to AVX-512 directly (docs/ARCHITECTURE.md, "Lanes"). The
// lane arithmetic is the scalar arithmetic lane by lane, so the results are
// bit-identical for any LANES (tests/test_lanes.py).
//
// streamsim/build.py sets LANES (1, 4, 8 or 16) and, for LANES > 1, the
// shuffle masks LANE_* that turn three aligned vector loads of a packed (N, 3)
// array into x, y, z vectors and back; Pass.enqueue (streamsim/passes/base.py)
// launches n // LANES work-items and runs the remaining n % LANES particles
// through the LANES = 1 build of the same pass, at a global offset.
#ifndef STREAMSIM_LANES_H
#define STREAMSIM_LANES_H
#include "common.h"

#ifndef LANES
#define LANES 1
#endif

#if LANES == 1
typedef real realv;
typedef uint uintv;
#else
#if !defined(__clang__)
#error "LANES > 1 needs clang vector builtins (streamsim/build.py only sets it for CPU devices)"
#endif
#define LANES_CAT_(a, b) a##b
#define LANES_CAT(a, b) LANES_CAT_(a, b)
typedef LANES_CAT(REAL, LANES) realv;      // float16, double8, ...
typedef LANES_CAT(uint, LANES) uintv;
typedef LANES_CAT(ulong, LANES) ulongv;
#endif

// A 3-vector of lanes: component x holds the x of LANES particles.
typedef struct { realv x, y, z; } vec3;

inline vec3 vec3_make(realv x, realv y, realv z) { vec3 r = {x, y, z}; return r; }
inline vec3 vec3_splat(real s) { return vec3_make((realv)s, (realv)s, (realv)s); }
inline vec3 vec3_add(vec3 a, vec3 b) { return vec3_make(a.x + b.x, a.y + b.y, a.z + b.z); }
inline vec3 vec3_sub(vec3 a, vec3 b) { return vec3_make(a.x - b.x, a.y - b.y, a.z - b.z); }
inline vec3 vec3_scale(realv s, vec3 a) { return vec3_make(s * a.x, s * a.y, s * a.z); }
inline vec3 vec3_div(vec3 a, realv s) { return vec3_make(a.x / s, a.y / s, a.z / s); }
inline vec3 vec3_mul(vec3 a, vec3 b) { return vec3_make(a.x * b.x, a.y * b.y, a.z * b.z); }
// fixed order x, y, z: numpy repeats it op for op
inline realv vec3_dot(vec3 a, vec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline vec3 vec3_cross(vec3 a, vec3 b) {
    return vec3_make(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x);
}
// P[k], P[k+1], P[k+2], the same in every lane
#define VEC3_PARAM(P, k) vec3_make((realv)((P)[(k)]), (realv)((P)[(k) + 1]), (realv)((P)[(k) + 2]))

// all three components finite, as a lane mask: x - x is 0 unless x is NaN or +-Inf
#define FINITE3(p) ((((p).x - (p).x) == R(0.0)) & (((p).y - (p).y) == R(0.0)) & \
                    (((p).z - (p).z) == R(0.0)))
#if LANES == 1
#define SQRTV(x) SQRT(x)
#define FLOORV(x) FLOOR(x)
// a comparison as a 0/1 weight
#define WEIGHT(cond) ((cond) ? R(1.0) : R(0.0))
#define ANY(cond) (cond)
#define TO_REALV(u) ((real)(u))
#define TO_UINTV(r) ((uint)(r))
#define LANE_IDS(i0) (i0)
#define MUL_HI(a, b) mul_hi((a), (b))
#else
// PoCL's vector sqrt and floor are library calls: one per LANES particles, and
// correctly rounded (sqrt under -cl-fp32-correctly-rounded-divide-sqrt), like the intrinsics.
#define SQRTV(x) sqrt(x)
#define FLOORV(x) floor(x)
// vector comparisons give -1 (true) or 0 per lane, of the width of the operands
#define WEIGHT(cond) __builtin_convertvector(-(cond), realv)
// any lane true: an inlined OR of halves (PoCL's any() is a call, and a call on every
// block spills the whole lane state around it)
#define ANY(cond) lane_any(cond)
#define LANE_ANY_HALVES(T, H) ALWAYS_INLINE __attribute__((overloadable)) int lane_any(T m) { \
    return lane_any((H)(m.lo | m.hi)); }
ALWAYS_INLINE __attribute__((overloadable)) int lane_any(int m) { return m != 0; }
ALWAYS_INLINE __attribute__((overloadable)) int lane_any(long m) { return m != 0; }
LANE_ANY_HALVES(int2, int) LANE_ANY_HALVES(int4, int2) LANE_ANY_HALVES(int8, int4)
LANE_ANY_HALVES(int16, int8) LANE_ANY_HALVES(long2, long) LANE_ANY_HALVES(long4, long2)
LANE_ANY_HALVES(long8, long4) LANE_ANY_HALVES(long16, long8)
#define TO_REALV(u) __builtin_convertvector((u), realv)
#define TO_UINTV(r) __builtin_convertvector((r), uintv)
#define LANE_IDS(i0) ((uintv)(i0) + (uintv)(LANE_IOTA))
// high word of a 32x32-bit product, lane-wise: widen, multiply, shift (vpmuludq)
#define MUL_HI(a, b) __builtin_convertvector((__builtin_convertvector((uintv)(a), ulongv) \
                                              * __builtin_convertvector((b), ulongv)) >> 32, uintv)
#endif
// all three components finite, as a lane mask: x - x is 0 unless x is NaN or +-Inf
#define FINITE3(p) ((((p).x - (p).x) == R(0.0)) & (((p).y - (p).y) == R(0.0)) & \
                    (((p).z - (p).z) == R(0.0)))
// lanes where the mask (a comparison of reals) holds take a, the others b, bit for bit
// (no arithmetic: safe when b or a is Inf or NaN in the lanes not taken)
#define VEC3_SELECT(mask, a, b) vec3_make((mask) ? (a).x : (b).x, (mask) ? (a).y : (b).y, \
                                          (mask) ? (a).z : (b).z)

// Block b of a packed (N, 3) array: particles LANES b ... LANES b + LANES - 1.
#if LANES == 1
inline vec3 vec3_load(__global const real *p, size_t b) {
    return vec3_make(p[3 * b], p[3 * b + 1], p[3 * b + 2]);
}
inline void vec3_store(vec3 v, __global real *p, size_t b) {
    p[3 * b] = v.x; p[3 * b + 1] = v.y; p[3 * b + 2] = v.z;
}
#else
// three aligned vector loads (the block starts at 3 LANES b elements, a multiple of
// LANES: OpenCL buffers are aligned far beyond 3 vectors), then two shuffles per component
inline vec3 vec3_load(__global const real *p, size_t b) {
    __global const realv *q = (__global const realv *)(p + 3 * LANES * b);
    const realv a = q[0], m = q[1], c = q[2];
    return vec3_make(
        __builtin_shufflevector(__builtin_shufflevector(a, m, LANE_DEINT_X_AB), c, LANE_DEINT_X_C),
        __builtin_shufflevector(__builtin_shufflevector(a, m, LANE_DEINT_Y_AB), c, LANE_DEINT_Y_C),
        __builtin_shufflevector(__builtin_shufflevector(a, m, LANE_DEINT_Z_AB), c, LANE_DEINT_Z_C));
}
inline void vec3_store(vec3 v, __global real *p, size_t b) {
    __global realv *q = (__global realv *)(p + 3 * LANES * b);
    q[0] = __builtin_shufflevector(__builtin_shufflevector(v.x, v.y, LANE_INT_0_XY), v.z, LANE_INT_0_Z);
    q[1] = __builtin_shufflevector(__builtin_shufflevector(v.x, v.y, LANE_INT_1_XY), v.z, LANE_INT_1_Z);
    q[2] = __builtin_shufflevector(__builtin_shufflevector(v.x, v.y, LANE_INT_2_XY), v.z, LANE_INT_2_Z);
}
#endif
// Block b of a per-particle scalar attribute (real or uint)
#define LANE_LOAD(type, p, b) (((__global const type *)(p))[(b)])
#define LANE_STORE(type, value, p, b) (((__global type *)(p))[(b)] = (value))

// The work-item's block, and the guard for a padded global size: a block is
// processed only when all its LANES particles exist (the host sends the rest
// to the LANES = 1 build).
#define LANE_BLOCK_OR_RETURN(b, n) const size_t b = get_global_id(0); \
    if (LANES * b + LANES > (size_t)(n)) return

#endif
