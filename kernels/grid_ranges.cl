// grid_ranges: the cell start table from the sorted keys.
//
// cell_start[c] = number of particles with key < c, for c = 0 .. NCELLS (so a
// cell's particles are cell_start[c] .. cell_start[c+1]-1, empty cells included).
// n + 1 work-items: work-item i writes the cells in (key[i-1], key[i]] (with
// key[-1] = -1 and key[n] = NCELLS): each entry is written by exactly one
// work-item, no clear pass, no atomics. A table, not a state update.
#include "grid.h"

__kernel void grid_ranges(const uint n, __global const uint *restrict sorted_keys,
                          __global uint *restrict cell_start_out) {
    const uint i = get_global_id(0);
    if (i > n) return;
    const uint lo = i == 0 ? 0u : sorted_keys[i - 1] + 1u;
    const uint hi = i == n ? GRID_NCELLS : sorted_keys[i];
    for (uint c = lo; c <= hi; ++c) cell_start_out[c] = i;
}
