// sort_scatter: stable scatter of (key, value) by one digit (radix sort, pass 3 of 3).
//
// Work-item g walks its chunk in order and sends each key to
// base(digit) + offset(digit, chunk) + (how many earlier keys of this chunk had
// that digit). Equal digits keep their input order (stable), so after the last
// digit the keys are sorted and ties keep the order of the first pass (particle
// id, see grid_assign.cl). Every output slot is written exactly once; no atomics.
#include "common.h"

__kernel void sort_scatter(const uint n, const uint chunk, const uint nchunks, const uint shift,
                           __global const uint *restrict keys_in, __global const uint *restrict values_in,
                           __global const uint *restrict offsets, __global const uint *restrict totals,
                           __global uint *restrict keys_out, __global uint *restrict values_out) {
    const uint g = get_global_id(0);
    if (g >= nchunks) return;
    uint next[RADIX];
    uint base = 0;
    for (uint d = 0; d < RADIX; ++d) {
        next[d] = base + offsets[d * nchunks + g];
        base += totals[d];
    }
    const uint lo = g * chunk, hi = min(lo + chunk, n);
    for (uint i = lo; i < hi; ++i) {
        const uint k = keys_in[i];
        const uint o = next[(k >> shift) & (RADIX - 1)]++;
        keys_out[o] = k;
        values_out[o] = values_in[i];
    }
}
