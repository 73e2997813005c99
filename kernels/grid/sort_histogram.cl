// sort_histogram: one digit's histogram per chunk of keys (radix sort, pass 1 of 3).
//
// The neighbour sort is a least-significant-digit radix sort built from three
// deterministic passes per digit: sort_histogram (counts per chunk), sort_scan
// (exclusive prefix sums), sort_scatter (stable scatter). Work-item g owns the
// keys g*chunk .. g*chunk+chunk-1 and counts them serially in private memory, so
// there are no atomics and the counts do not depend on the work-group size.
// counts is digit-major: counts[d * nchunks + g].
#include "common.h"

__kernel void sort_histogram(const uint n, const uint chunk, const uint nchunks, const uint shift,
                             __global const uint *restrict keys, __global uint *restrict counts) {
    const uint g = get_global_id(0);
    if (g >= nchunks) return;
    uint hist[RADIX];
    for (uint d = 0; d < RADIX; ++d) hist[d] = 0;
    const uint lo = g * chunk, hi = min(lo + chunk, n);
    for (uint i = lo; i < hi; ++i) hist[(keys[i] >> shift) & (RADIX - 1)] += 1;
    for (uint d = 0; d < RADIX; ++d) counts[d * nchunks + g] = hist[d];
}
