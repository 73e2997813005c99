// triad.cl: the STREAM triad a[i] = b[i] + s * c[i], the memory-bandwidth yardstick.
//
// McCalpin's STREAM benchmark (https://www.cs.virginia.edu/stream/) counts
// 3 arrays x sizeof(element) bytes per element moved (b and c read, a written;
// write-allocate traffic is not counted). streamsim/bandwidth.py times it on
// the device that runs the passes, as the ceiling for their effective GB/s.
//
// Each work-item handles WIDTH consecutive elements as one vector (realW):
// WIDTH is a build define (1, 2, 4, 8 or 16; default 8, the fastest measured on
// PoCL's CPU device here, see bandwidth.py), so n counts vectors, not elements.
// FP_CONTRACT is off (common.h): b + s * c is a multiply then an add; the
// kernel is bound by memory traffic, not by the arithmetic.
#include "common.h"

#ifndef WIDTH
#define WIDTH 8
#endif

#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#if WIDTH == 1
typedef real realW;
#else
typedef CAT(REAL, WIDTH) realW;   // float8, double4, ...
#endif

kernel void triad(const uint n, global realW *restrict a, global const realW *restrict b,
                  global const realW *restrict c, const real s)
{
    const uint i = get_global_id(0);
    if (i >= n)
        return;
    a[i] = b[i] + s * c[i];
}
