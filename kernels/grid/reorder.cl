// reorder: gather one attribute into sorted order, dst[i] = src[perm[i]].
//
// The ping-pong half of the neighbour sort: after it, particles that are close in
// space are close in memory, so gather passes read neighbour data in runs.
// A bit copy: WORD is uint for float32 and uint32 attributes, ulong for float64,
// COMPONENTS is 1 or 3. Work-item i writes only dst[i] and never reads dst.
#include "common.h"

__kernel void reorder(const uint n, __global const uint *restrict perm,
                      __global const WORD *restrict src, __global WORD *restrict dst) {
    const uint i = get_global_id(0);
    if (i >= n) return;
    const uint j = perm[i];
    for (uint k = 0; k < COMPONENTS; ++k) dst[i * COMPONENTS + k] = src[j * COMPONENTS + k];
}
