// grid_assign: the cell key of every particle, written in particle-id order.
//
// This is the first pass of the neighbour sort, not a state update. Work-item i
// reads particle i (current order) and writes key/value at slot id[i]: the ids
// are a permutation of 0..n-1, so each slot is written exactly once, with no
// atomics, and the result is the same whatever the current order. The stable
// radix passes that follow then sort by (cell key, particle id): ties are broken
// by id, so the sorted order depends only on positions and ids, never on the
// order the state happened to be in, and a run is bitwise reproducible.
// Without HAS_ID the slot is i (ties broken by current index).
#include "grid.h"

__kernel void grid_assign(const uint n, GRID_ARGS,
                          __global const real *restrict position,
#ifdef HAS_ID
                          __global const uint *restrict id,
#endif
                          __global uint *restrict key_out, __global uint *restrict value_out) {
    const uint i = get_global_id(0);
    if (i >= n) return;
    const real3 p = LOAD3(position, i);
    const int3 c = GRID_CELL(p);
#ifdef HAS_ID
    const uint slot = id[i];
#else
    const uint slot = i;
#endif
    key_out[slot] = GRID_KEY(c);
    value_out[slot] = i;
}
