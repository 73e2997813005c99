// nbody.h: what nbody_accelerate.cl and nbody_potential.cl share.
//
// Both are all-pairs gathers: work-item i owns body i and walks every body j in
// tiles of TILE bodies that the work-group copies into local memory as a
// structure of arrays (x[], y[], z[], weight[]). The inner loop over j is written
// with explicit vectors of VW lanes (float16 / double8 by default, one 512-bit
// register) because PoCL does not vectorize a loop over j nested inside its
// work-item loop: a plain scalar loop runs scalar (about 0.4-0.7 G pairs/s here).
//
// Defines (all optional):
//   TILE           bodies per local-memory tile, a multiple of VW (default 16 KiB
//                  of tile: 1024 float, 512 double; 256 with VW = 1)
//   VW             lanes per vector: 1, 2, 4, 8 or 16 (default: 64 bytes' worth)
//   UNSOFTENED     eps == 0: pairs at distance 0 (i == j, coincident bodies) add 0
//   FAST_MATH      r^-1 and r^-3 from a hardware estimate only (see below)
//   NBODY_PORTABLE never use the x86 AVX-512 path (for testing the portable one)
//
// Why the loops look the way they do on PoCL (3.x, LLVM 14, pthread device):
// * PoCL inserts an implicit barrier into every innermost loop whose trip count
//   is the same for all work-items, in kernels that already have barriers. The
//   work-item loop then runs *inside* our j loop and every accumulator goes
//   through memory on every iteration (2-5x slower here). NBODY_PRIVATE_COUNT
//   makes the trip count depend, vacuously, on the local id, so the loop stays ours.
// * Built-in functions (sqrt, rsqrt, fma, vload16, ...) are calls: the PyPI
//   PoCL's builtin library is compiled for skylake-avx512, the kernel for the
//   host CPU (rocketlake here), whose feature list lacks one of the library's
//   (clwb), so LLVM refuses to inline them; a call in the inner loop spills
//   every vector register (the SysV ABI saves none). The hot loop
//   therefore uses only operators: vector loads through __local vec pointers,
//   a*b+c contracted to FMA by the FP_CONTRACT pragma below, and on x86 with
//   AVX-512 the rsqrt14 instruction through its clang builtin.
#ifndef STREAMSIM_NBODY_H
#define STREAMSIM_NBODY_H

#ifndef VW
#ifdef REAL_IS_DOUBLE
#define VW 8
#else
#define VW 16
#endif
#endif

#define NBODY_CAT_(a, b) a##b
#define NBODY_CAT(a, b) NBODY_CAT_(a, b)
#if VW == 1
typedef real vec;
#ifdef REAL_IS_DOUBLE
typedef long ivec;
#else
typedef int ivec;
#endif
#else
typedef NBODY_CAT(REAL, VW) vec;
#ifdef REAL_IS_DOUBLE
typedef NBODY_CAT(long, VW) ivec;
#else
typedef NBODY_CAT(int, VW) ivec;
#endif
#endif

#ifndef TILE
#if VW == 1
#define TILE 256
#elif defined(REAL_IS_DOUBLE)
#define TILE 512
#else
#define TILE 1024
#endif
#endif
#if TILE % VW != 0 || TILE < VW
#error "TILE must be a positive multiple of VW"
#endif
#define NT (TILE / VW)          // vectors per tile

// The x86 path: 512-bit vectors, clang's AVX-512 builtins (PoCL on an AVX-512 CPU).
#ifdef REAL_IS_DOUBLE
#define NBODY_REAL_BYTES 8
#else
#define NBODY_REAL_BYTES 4
#endif
#if defined(__AVX512F__) && defined(__clang__) && !defined(NBODY_PORTABLE) && \
    VW * NBODY_REAL_BYTES == 64
#define NBODY_AVX512 1
#endif

// Explicit FMA contraction from here on: a*b+c becomes one fused multiply-add
// (correctly rounded once, so no less accurate than the separate operations).
// common.h turns contraction off for the other kernels; these two say so here.
#pragma OPENCL FP_CONTRACT ON

// The j-loop trip count as the compiler must see it: uniform in fact (lid < 2^31),
// not provably so (see the PoCL note above).
#define NBODY_PRIVATE_COUNT(count, lid) ((count) | ((uint)(lid) & 0x80000000u))

// r^-3 and r^-1 for r2 = r^2 > 0.
//
// Portable path: 1 / (r2 * sqrt(r2)) and 1 / sqrt(r2), from correctly rounded
// operations.
//
// AVX-512 path: y0 = rsqrt14(r2) has relative error below 2^-14, so with
// u = 1 - r2 y0^2 (|u| < 2^-13) the exact values are
//     r^-3 = y0^3 (1 - u)^(-3/2) = y0^3 (1 + 3/2 u + 15/8 u^2 + 35/16 u^3 + 315/128 u^4 ...)
//     r^-1 = y0   (1 - u)^(-1/2) = y0   (1 + 1/2 u + 3/8 u^2 + 5/16 u^3 + 35/128 u^4 ...)
// and the series is cut where the next term is below half an ulp: after u^2
// for float (next 35/16 u^3 < 5e-12), after u^4 for double (next < 1e-19).
// Nothing is divided or square-rooted, so the loop runs on the two FMA ports
// instead of the divider (sqrt + div cost ~20 cycles per 16 lanes here).
// Measured (every float32 in [1, 4), which covers all mantissas and both
// exponent parities; other binades scale exactly): r^-3 within 1.42 ulp and
// r^-1 within 0.85 ulp, unbiased; float64 within 0.5 ulp on 4M samples. The
// portable path measures 2.4 / 1.5 ulp.
//
// FAST_MATH: the estimate alone (AVX-512: rsqrt14, relative error of r^-3 up
// to 3 * 2^-14 ~ 2e-4; elsewhere native_rsqrt). Only on request
// (streamsim.nbody: fast_math=True), never by default.
#ifdef NBODY_AVX512
inline vec nbody_rsqrt14(vec r2) {
#ifdef REAL_IS_DOUBLE
    return __builtin_ia32_rsqrt14pd512_mask(r2, r2, (unsigned char)0xff);
#else
    return __builtin_ia32_rsqrt14ps512_mask(r2, r2, (unsigned short)0xffff);
#endif
}
#endif

inline vec nbody_inv_r3(vec r2) {
#if defined(NBODY_AVX512) && defined(FAST_MATH)
    vec y0 = nbody_rsqrt14(r2);
    return y0 * y0 * y0;
#elif defined(NBODY_AVX512)
    vec y0 = nbody_rsqrt14(r2);
    vec y2 = y0 * y0;
    vec u = (real)1 - r2 * y2;
    vec y3 = y2 * y0;
#ifdef REAL_IS_DOUBLE
    vec p = (real)1.5 + u * ((real)1.875 + u * ((real)2.1875 + u * (real)2.4609375));
#else
    vec p = (real)1.5 + u * (real)1.875;
#endif
    return y3 + y3 * (u * p);
#elif defined(FAST_MATH)
    vec y = native_rsqrt(r2);
    return y * y * y;
#else
    return (real)1 / (r2 * sqrt(r2));
#endif
}

inline vec nbody_inv_r(vec r2) {
#if defined(NBODY_AVX512) && defined(FAST_MATH)
    return nbody_rsqrt14(r2);
#elif defined(NBODY_AVX512)
    vec y0 = nbody_rsqrt14(r2);
    vec u = (real)1 - r2 * (y0 * y0);
#ifdef REAL_IS_DOUBLE
    vec p = (real)0.5 + u * ((real)0.375 + u * ((real)0.3125 + u * (real)0.2734375));
#else
    vec p = (real)0.5 + u * (real)0.375;
#endif
    return y0 + y0 * (u * p);
#elif defined(FAST_MATH)
    return native_rsqrt(r2);
#else
    return (real)1 / sqrt(r2);
#endif
}

// Sum of the lanes of v, as a balanced tree.
inline real nbody_hsum(vec v) {
#if VW == 1
    return v;
#else
#if VW >= 16
    NBODY_CAT(REAL, 8) v8 = v.lo + v.hi;
#elif VW == 8
    NBODY_CAT(REAL, 8) v8 = v;
#endif
#if VW >= 8
    NBODY_CAT(REAL, 4) v4 = v8.lo + v8.hi;
#elif VW == 4
    NBODY_CAT(REAL, 4) v4 = v;
#endif
#if VW >= 4
    NBODY_CAT(REAL, 2) v2 = v4.lo + v4.hi;
#else
    NBODY_CAT(REAL, 2) v2 = v;
#endif
    return v2.x + v2.y;
#endif
}

// Copy bodies base .. base+TILE-1 into the SoA tile; bodies past n get weight 0
// (and the position of body n-1, so that every value stays finite). Weights are
// the masses with PER_BODY_MASS, else 1, and are only written if need_weight.
// The work-group shares the copy, each work-item taking every lsz-th entry, so
// any local size works. Call between two barriers.
inline void nbody_fill_tile(__local vec *tx, __local vec *ty, __local vec *tz, __local vec *tw,
                            const uint base, const uint n, const uint lid, const uint lsz,
                            __global const real *position, __global const real *weight,
                            const int need_weight) {
    __local real *sx = (__local real *)tx, *sy = (__local real *)ty, *sz = (__local real *)tz,
                 *sw = (__local real *)tw;
#ifdef NBODY_AVX512
    // A full tile is 3 * TILE contiguous reals, 64-byte aligned when the buffers are
    // (base is a multiple of TILE; checked, else the scalar copy below): load VW
    // bodies as three 512-bit vectors and de-interleave x, y, z with six shuffles.
    if (n - base >= TILE && (((size_t)position | (size_t)weight) & 63) == 0) {
        __global const vec *p = (__global const vec *)(position + 3 * (size_t)base);
        for (uint c = lid; c < NT; c += lsz) {
            if (need_weight) {
#ifdef PER_BODY_MASS
                tw[c] = ((__global const vec *)(weight + base))[c];
#else
                tw[c] = (vec)1;
#endif
            }
            vec a = p[3 * c], b = p[3 * c + 1], d = p[3 * c + 2];
#ifdef REAL_IS_DOUBLE
            vec px = __builtin_shufflevector(a, b, 0, 3, 6, 9, 12, 15, -1, -1);
            vec py = __builtin_shufflevector(a, b, 1, 4, 7, 10, 13, -1, -1, -1);
            vec pz = __builtin_shufflevector(a, b, 2, 5, 8, 11, 14, -1, -1, -1);
            tx[c] = __builtin_shufflevector(px, d, 0, 1, 2, 3, 4, 5, 10, 13);
            ty[c] = __builtin_shufflevector(py, d, 0, 1, 2, 3, 4, 8, 11, 14);
            tz[c] = __builtin_shufflevector(pz, d, 0, 1, 2, 3, 4, 9, 12, 15);
#else
            vec px = __builtin_shufflevector(a, b, 0, 3, 6, 9, 12, 15, 18, 21, 24, 27, 30,
                                             -1, -1, -1, -1, -1);
            vec py = __builtin_shufflevector(a, b, 1, 4, 7, 10, 13, 16, 19, 22, 25, 28, 31,
                                             -1, -1, -1, -1, -1);
            vec pz = __builtin_shufflevector(a, b, 2, 5, 8, 11, 14, 17, 20, 23, 26, 29,
                                             -1, -1, -1, -1, -1, -1);
            tx[c] = __builtin_shufflevector(px, d, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10,
                                            17, 20, 23, 26, 29);
            ty[c] = __builtin_shufflevector(py, d, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10,
                                            18, 21, 24, 27, 30);
            tz[c] = __builtin_shufflevector(pz, d, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9,
                                            16, 19, 22, 25, 28, 31);
#endif
        }
        return;
    }
#endif
    for (uint t = lid; t < TILE; t += lsz) {
        const uint j = base + t;
        const uint jj = j < n ? j : n - 1;
        sx[t] = position[3 * jj];
        sy[t] = position[3 * jj + 1];
        sz[t] = position[3 * jj + 2];
        if (need_weight) {
#ifdef PER_BODY_MASS
            sw[t] = j < n ? weight[jj] : (real)0;
#else
            sw[t] = j < n ? (real)1 : (real)0;
#endif
        }
    }
}


// The common start of both gather kernels: the tile arrays, body i (clamped for the
// work-items past n, which still help copy tiles), its position broadcast to every
// lane, and a null mass pointer when masses are equal.
#ifdef PER_BODY_MASS
#define NBODY_NULL_MASS
#else
#define NBODY_NULL_MASS __global const real *mass_of = 0;
#endif
#define NBODY_PROLOGUE                                                                   \
    NBODY_NULL_MASS                                                                      \
    __local vec tx[NT], ty[NT], tz[NT], tw[NT];                                          \
    const uint lid = get_local_id(0), lsz = get_local_size(0);                           \
    const uint i = get_global_id(0);                                                     \
    const uint ii = i < n ? i : n - 1;                                                   \
    const vec xi = position[3 * ii], yi = position[3 * ii + 1], zi = position[3 * ii + 2]; \
    const vec e2 = eps2;

#endif
