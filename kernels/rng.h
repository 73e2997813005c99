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

#define PHILOX_M0 0xD2511F53u
#define PHILOX_M1 0xCD9E8D57u
#define PHILOX_W0 0x9E3779B9u
#define PHILOX_W1 0xBB67AE85u

inline uint4 philox4x32_10(uint4 ctr, uint2 key) {
    for (int round = 0; round < 10; ++round) {
        uint hi0 = mul_hi(PHILOX_M0, ctr.x), lo0 = PHILOX_M0 * ctr.x;
        uint hi1 = mul_hi(PHILOX_M1, ctr.z), lo1 = PHILOX_M1 * ctr.z;
        ctr = (uint4)(hi1 ^ ctr.y ^ key.x, lo1, hi0 ^ ctr.w ^ key.y, lo0);
        key += (uint2)(PHILOX_W0, PHILOX_W1);
    }
    return ctr;
}

// Top 24 bits as a uniform in [0, 1): exact in float and double alike, so a
// float32 and a float64 run draw the same numbers.
inline real uniform24(uint r) { return (real)(r >> 8) * R(5.9604644775390625e-08); }

#endif
