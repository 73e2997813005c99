// rng.h: Philox4x32-10, a counter-based random number generator.
//
// Salmon, Moraes, Dror & Shaw (2011), "Parallel random numbers: as easy as
// 1, 2, 3", SC'11. The output depends only on (counter, key), so a particle's
// draws are a pure function of (seed, particle id, birth count, block): no
// state, no dependence on launch order or work-group size.
// streamsim/rng.py is the same function in numpy (checked against the
// Random123 known-answer vectors).
#ifndef STREAMSIM_RNG_H
#define STREAMSIM_RNG_H
#include "lanes.h"

#define PHILOX_M0 0xD2511F53u
#define PHILOX_M1 0xCD9E8D57u
#define PHILOX_W0 0x9E3779B9u
#define PHILOX_W1 0xBB67AE85u

// Lane-wise: the counter words are uintv (one counter per lane), the key is uniform.
typedef struct { uintv x, y, z, w; } philox_words;

inline philox_words philox4x32_10(philox_words ctr, uint2 key) {
#pragma unroll
    for (int round = 0; round < 10; ++round) {   // unrolled: no inner loop to stop vectorizing
        uintv hi0 = MUL_HI(PHILOX_M0, ctr.x), lo0 = PHILOX_M0 * ctr.x;
        uintv hi1 = MUL_HI(PHILOX_M1, ctr.z), lo1 = PHILOX_M1 * ctr.z;
        philox_words next = {hi1 ^ ctr.y ^ key.x, lo1, hi0 ^ ctr.w ^ key.y, lo0};
        ctr = next;
        key += (uint2)(PHILOX_W0, PHILOX_W1);
    }
    return ctr;
}

// Top 24 bits as a uniform in [0, 1): exact in float and double alike, so a
// float32 and a float64 run draw the same numbers.
inline realv uniform24(uintv r) { return TO_REALV(r >> 8) * R(5.9604644775390625e-08); }

// cos(2 pi u) and sin(2 pi u) for u in [0, 1), with no call to the math library:
// PoCL's sin/cos are calls, and a call anywhere in a kernel keeps its work-item loop
// from vectorizing (a fountain step ran 2.2x slower). Quadrant from 4u, then Taylor
// series of cos and sin on theta in [0, pi/2) in nested (Horner) form,
//   sin t = t (1 - t^2/(2*3) (1 - t^2/(4*5) (1 - ...))),  cos t = 1 - t^2/(1*2) (1 - ...),
// SINCOS_TERMS = 11 terms: truncation (pi/2)^23 / 23! ~ 1e-18, below float64 rounding.
// streamsim/rng.py: sincos_turns is the same arithmetic in numpy.
#define SINCOS_TERMS 11
inline void sincos_turns(realv u, realv *c, realv *s) {
    realv q = u * R(4.0);
    realv k = FLOORV(q);
    realv t = (q - k) * R(1.5707963267948966);
    realv t2 = t * t, cs = R(1.0), sn = R(1.0);
#pragma unroll
    for (int j = SINCOS_TERMS; j >= 1; --j) {
        sn = R(1.0) - t2 * sn / (real)((2 * j) * (2 * j + 1));
        cs = R(1.0) - t2 * cs / (real)((2 * j - 1) * (2 * j));
    }
    sn = t * sn;
    // rotate by the quadrant k: (c, s) -> (-s, c) -> (-c, -s) -> (s, -c)
    realv c1 = k == R(1.0) ? -sn : (k == R(2.0) ? -cs : (k == R(3.0) ? sn : cs));
    realv s1 = k == R(1.0) ? cs : (k == R(2.0) ? -sn : (k == R(3.0) ? -cs : sn));
    *c = c1;
    *s = s1;
}

#endif
