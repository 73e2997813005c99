// grid.h: the uniform neighbour grid shared by grid_assign and every gather pass.
//
// NeighbourGrid (streamsim/grid.py) compiles these passes with GRID_DIM (2 or 3:
// in 2D the z loop and z cell are compiled out) and passes the grid's origin,
// inverse cell size and cells per axis as kernel arguments (GRID_ARGS), so one
// build serves every grid.
//
// Cell coordinates use floor(), not truncation: (int)(-0.5f) is 0 but the
// point lies in cell -1. A hash grid that truncates puts x = -0.5 and
// x = +0.5 in the same cell and misses neighbours across the origin.
// Coordinates outside the grid are clamped to the edge cells (per axis). Clamping
// is monotone and 1-Lipschitz on the integer cell index, so two points closer than
// one cell size on an axis still land in the same or adjacent cells: the
// 3^DIM-cell search stays exact, it only gets slower if many particles pile up
// in an edge cell. NaN clamps to cell 0 (fmax returns the non-NaN operand).
//
// Cell key: x fastest, key = cx + NX*(cy + NY*cz). Particles are sorted by
// (key, particle id), so the three cells cx-1..cx+1 of one (cy, cz) row are one
// contiguous run of sorted particles: a gather visits 3^(DIM-1) runs, not
// 3^DIM cells. cell_start has NX*NY*NZ + 1 entries: cell_start[c] is the number
// of particles with key < c, so cells c0..c1 hold sorted particles
// cell_start[c0] .. cell_start[c1 + 1] - 1.
#ifndef STREAMSIM_GRID_H
#define STREAMSIM_GRID_H

#include "common.h"

// Kernel parameters every grid pass takes, in this order (NeighbourGrid.arguments()).
#define GRID_ARGS const real grid_ox, const real grid_oy, const real grid_oz, \
                  const real grid_inv_cell, const int grid_nx, const int grid_ny, \
                  const int grid_nz, __global const uint *restrict cell_start
#define GRID_NX grid_nx
#define GRID_NY grid_ny
#if GRID_DIM == 2
#define GRID_NZ 1
#else
#define GRID_NZ grid_nz
#endif

// (PoCL's floor/fmin/fmax/min/max are out-of-line calls, and every call spills the
// registers of the gather loops around it: intrinsics and ?: here.)
#define GRID_IMAX(a, b) ((a) > (b) ? (a) : (b))
#define GRID_IMIN(a, b) ((a) < (b) ? (a) : (b))

inline int grid_axis(const real x, const real origin, const real inv_cell, const int cells) {
    real c = FLOOR((x - origin) * inv_cell);          // floor: correct below the origin
    c = c > (real)0 ? c : (real)0;                    // clamp to the grid (NaN -> 0)
    c = c < (real)(cells - 1) ? c : (real)(cells - 1);
    return (int)c;
}

// The (clamped) cell of point p: x, y, z cell coordinates.
#define GRID_CELL(p) ((int3)(grid_axis((p).x, grid_ox, grid_inv_cell, GRID_NX), \
                             grid_axis((p).y, grid_oy, grid_inv_cell, GRID_NY), \
                             GRID_DIM == 2 ? 0 : grid_axis((p).z, grid_oz, grid_inv_cell, GRID_NZ)))

#define GRID_KEY(c) ((uint)(c).x + (uint)GRID_NX * ((uint)(c).y + (uint)GRID_NY * (uint)(c).z))

// The key of cell (0, gy, gz): the start of one row of cells along x.
#define GRID_ROW(gy, gz) ((uint)GRID_NX * ((uint)(gy) + (uint)GRID_NY * (uint)(gz)))

// for each run [j0, j1) of sorted particles in the 27 cells (9 in 2D) around cell c
// (an int3 from GRID_CELL), clipped to the grid: one run per (cy, cz) row, since
// cells cx-1..cx+1 of a row are contiguous in (key, id) order. (The innermost
// for runs its body once, to declare j0 and j1; `continue` in it ends the run.)
#define GRID_FOR_EACH_RUN(c, j0, j1)                                                      \
    for (int gz_ = GRID_IMAX((c).z - 1, 0); gz_ <= GRID_IMIN((c).z + 1, GRID_NZ - 1); ++gz_) \
        for (int gy_ = GRID_IMAX((c).y - 1, 0); gy_ <= GRID_IMIN((c).y + 1, GRID_NY - 1); ++gy_) \
            for (uint j0 = cell_start[GRID_ROW(gy_, gz_) + (uint)GRID_IMAX((c).x - 1, 0)],   \
                      j1 = cell_start[GRID_ROW(gy_, gz_) + (uint)GRID_IMIN((c).x + 1, GRID_NX - 1) + 1u], \
                      once_ = 1; once_; once_ = 0)

// for each candidate neighbour j of a particle in cell c: every particle of the runs
// above, the particle itself included (the caller tests the distance).
//
//     const int3 c = GRID_CELL(xi);
//     GRID_FOR_EACH_CANDIDATE(c, j) { ... position[j] ... }
#define GRID_FOR_EACH_CANDIDATE(c, j)                                                     \
    GRID_FOR_EACH_RUN(c, j##_lo_, j##_hi_)                                                \
        for (uint j = j##_lo_; j < j##_hi_; ++j)

#endif
