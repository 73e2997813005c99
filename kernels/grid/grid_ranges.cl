// grid_ranges: the cell start table from the sorted keys.
//
// cell_start[c] = number of particles with key < c, for c = 0 .. NCELLS (so a
// cell's particles are cell_start[c] .. cell_start[c+1]-1, empty cells included).
// The host first fills the table with n (the value of every entry past the last
// key); work-item i < n then writes the cells in (key[i-1], key[i]] (key[-1] = -1)
// with i. Each entry is written by exactly one work-item or only by the fill:
// no atomics, no order dependence. (Letting one work-item write the whole tail
// after the last key made it run alone over the empty air above the fluid.)
// A table, not a state update.
#include "grid.h"

__kernel void grid_ranges(const uint n, __global const uint *restrict sorted_keys,
                          __global uint *restrict cell_start_out) {
    const uint i = get_global_id(0);
    if (i >= n) return;
    const uint lo = i == 0 ? 0u : sorted_keys[i - 1] + 1u;
    const uint hi = sorted_keys[i];
    for (uint c = lo; c <= hi; ++c) cell_start_out[c] = i;
}
