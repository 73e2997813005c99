// sort_scan: exclusive prefix sums of the chunk histograms (radix sort, pass 2 of 3).
//
// Work-item d scans digit d's row of counts over the chunks in order, giving each
// chunk's offset within the digit, and the digit's total. sort_scatter adds the
// digit bases (a scan of the RADIX totals). Integer sums: exact, order-free.
#include "common.h"

__kernel void sort_scan(const uint nchunks, __global const uint *restrict counts,
                        __global uint *restrict offsets, __global uint *restrict totals) {
    const uint d = get_global_id(0);
    if (d >= RADIX) return;
    uint s = 0;
    for (uint g = 0; g < nchunks; ++g) {
        offsets[d * nchunks + g] = s;
        s += counts[d * nchunks + g];
    }
    totals[d] = s;
}
