// grid_neighbours: every particle's neighbours within a radius, as explicit lists.
//
// For tests and diagnostics (the SPH passes loop over the grid directly): particle
// i writes count[i] and the first MAX_NEIGHBOURS indices j != i (sorted order,
// ascending within each run) with |x_i - x_j|^2 < radius^2 to list[i*MAX ..].
// The squared distance is spelled out, ((dx*dx + dy*dy) + dz*dz), with no FMA,
// so a host brute force in the same precision makes exactly the same decisions
// at distances that round to the radius. radius <= cell size, else the 3^DIM
// cells do not cover the sphere (NeighbourGrid checks). Writes index i's slots only.
#include "grid.h"

__kernel void grid_neighbours(const uint n, GRID_ARGS, const real radius2,
                              __global const real *restrict position,
                              __global uint *restrict count, __global uint *restrict list) {
    const uint i = get_global_id(0);
    if (i >= n) return;
    const real3 xi = LOAD3(position, i);
    const int3 c = GRID_CELL(xi);
    uint found = 0;
    GRID_FOR_EACH_CANDIDATE(c, j) {
        const real3 d = xi - LOAD3(position, j);
        const real r2 = (d.x * d.x + d.y * d.y) + d.z * d.z;
        if (j != i && r2 < radius2) {
            if (found < MAX_NEIGHBOURS) list[(size_t)i * MAX_NEIGHBOURS + found] = j;
            ++found;
        }
    }
    count[i] = found;
}
