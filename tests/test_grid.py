"""The neighbour grid: exact neighbour sets, a stable deterministic sort, exact tables.

Integer outputs (cell keys, permutations, cell tables, neighbour lists) are
compared exactly. Neighbour sets are checked against an O(N^2) brute force that
computes the squared distance in the state's precision with the kernel's operation
order ((dx*dx + dy*dy) + dz*dz, no FMA), so the decision at distances that round
to the radius is the same on both sides and equality can be exact.
"""
import numpy as np
import pytest

from streamsim.core.grid import NeighbourGrid
from streamsim.core.state import AttributeSpec, DeviceState

REAL = {"float32": np.float32, "float64": np.float64}
SPECS = [AttributeSpec("position", 3), AttributeSpec("velocity", 3), AttributeSpec("tag", 1),
         AttributeSpec("id", 1, kind="uint32"), AttributeSpec("flags", 1, kind="uint32")]


def make_state(device, positions, ids=None, precision="float32"):
    n = len(positions)
    st = DeviceState(device.context, device.queue, n, SPECS, precision)
    ids = np.arange(n, dtype=np.uint32) if ids is None else np.asarray(ids, np.uint32)
    st.upload("position", positions)
    # Values that identify their particle, so a reorder can be checked exactly.
    st.upload("velocity", np.stack([ids * 1.0, -ids * 2.0, ids + 0.5], axis=1))
    st.upload("tag", ids * 0.25)
    st.upload("id", ids)
    st.upload("flags", ids ^ 0xA5A5A5A5)
    return st


def make_grid(device, lo, cell, dims, precision="float32", **kw):
    return NeighbourGrid(device.context, device.queue, lo, cell, dims, precision=precision, **kw)


def brute_force(positions, radius, dtype):
    """{i: set of j != i with |x_i - x_j|^2 < radius^2}, in ``dtype``, kernel op order."""
    x = np.asarray(positions, dtype=dtype)
    r2max = dtype(dtype(radius) * dtype(radius))
    out = {}
    for i in range(len(x)):
        d = x[i] - x
        r2 = (d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]) + d[:, 2] * d[:, 2]
        js = np.flatnonzero(r2 < r2max)
        out[i] = set(js[js != i].tolist())
    return out


def grid_neighbour_sets(grid, state, radius):
    """The device's neighbour sets, by particle id."""
    lists = grid.neighbours(state, radius, max_neighbours=256)
    ids = state.download("id")
    return {int(ids[s]): set(ids[lst].tolist()) for s, lst in enumerate(lists)}


# --- inputs --------------------------------------------------------------------------
def random_points(rng, n=900):
    return rng.uniform([-1.7, -2.0, -0.9], [2.3, 1.9, 1.4], size=(n, 3))


def clustered_points(rng, n=900):
    # Dense blobs (tens of particles per cell), one of them across the grid's corner,
    # so some particles are outside the box and clamped into the edge cells.
    centres = np.array([[-1.9, -1.9, -0.9], [0.0, 0.1, 0.0], [2.6, 1.0, 1.3], [0.7, -1.2, 0.4]])
    k = rng.integers(0, len(centres), n)
    return centres[k] + rng.normal(0.0, 0.15, size=(n, 3))


def straddling_points(cell, lo):
    # A lattice of spacing cell/2 aligned with the cell faces: distances of exactly
    # one cell (= the radius, which must be excluded) and particles on the faces,
    # plus copies nudged by one ulp either way.
    g = np.arange(-1, 9) * (cell / 2)
    pts = np.stack(np.meshgrid(g, g, g[:4], indexing="ij"), -1).reshape(-1, 3) + np.array(lo)
    up = np.nextafter(pts, np.inf)
    down = np.nextafter(pts, -np.inf)
    return np.concatenate([pts, up[::7], down[::5]])


LO, CELL, DIMS = (-2.0, -2.0, -1.0), 0.5, (9, 8, 5)


@pytest.mark.parametrize("kind", ["random", "clustered", "straddling"])
@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_neighbour_sets_equal_brute_force(device, kind, precision):
    rng = np.random.default_rng({"random": 1, "clustered": 2, "straddling": 3}[kind])
    pts = {"random": lambda: random_points(rng), "clustered": lambda: clustered_points(rng),
           "straddling": lambda: straddling_points(CELL, LO)}[kind]()
    dtype = REAL[precision]
    pts = pts.astype(dtype)          # the brute force sees exactly the stored values
    ids = rng.permutation(len(pts)).astype(np.uint32)
    st = make_state(device, pts, ids, precision)
    grid = make_grid(device, LO, CELL, DIMS, precision)
    grid.update(st)
    got = grid_neighbour_sets(grid, st, CELL)
    want_by_index = brute_force(pts, CELL, dtype)
    want = {int(ids[i]): {int(ids[j]) for j in js} for i, js in want_by_index.items()}
    assert sum(len(v) for v in want.values()) > 5 * len(pts)   # not a vacuous comparison
    assert got == want
    if kind == "clustered":
        assert grid.outside(pts) > 0         # the clamped case is exercised


def test_neighbours_2d(device):
    rng = np.random.default_rng(4)
    pts = np.zeros((700, 3), np.float32)
    pts[:, :2] = rng.uniform(-1.3, 1.1, size=(700, 2))
    st = make_state(device, pts)
    grid = make_grid(device, (-1.0, -1.0, 0.0), 0.25, (8, 8, 1))   # some outside, clamped
    assert grid.dim == 2
    grid.update(st)
    got = grid_neighbour_sets(grid, st, 0.25)
    assert got == brute_force(pts, 0.25, np.float32)
    assert grid.outside(pts) > 0


def test_negative_coordinates_use_floor(device):
    # Pairs that straddle x = 0, y = 0, z = 0 at a spacing well under the radius: a
    # grid that truncates towards zero files x = -0.05 and x = +0.05 under the same
    # cell index and, with the origin at 0, loses every neighbour across it.
    xs = np.array([-0.95, -0.55, -0.05, 0.05, 0.45, 0.95])
    pts = np.stack(np.meshgrid(xs, xs, xs, indexing="ij"), -1).reshape(-1, 3).astype(np.float32)
    st = make_state(device, pts)
    grid = make_grid(device, (-1.0, -1.0, -1.0), 0.5, (4, 4, 4))
    grid.update(st)
    c = grid.cells_of(np.array([[-0.05, -0.55, -0.95], [0.05, 0.45, 0.95]]))
    assert c.tolist() == [[1, 0, 0], [2, 2, 3]]
    keys = grid.download()["sorted_keys"]
    assert np.array_equal(keys, grid.keys_of(st.download("position")))
    got = grid_neighbour_sets(grid, st, 0.5)
    assert got == brute_force(pts, 0.5, np.float32)
    def index(p):
        return int(np.flatnonzero(np.all(pts == np.float32(p), axis=1))[0])
    assert index((0.05, 0.05, 0.05)) in got[index((-0.05, -0.05, -0.05))]


def test_outside_clamped_and_counted(device):
    pts = np.array([[0.1, 0.1, 0.1], [-5.0, 0.2, 0.3], [0.2, 40.0, 0.1], [np.nan, 0.0, 0.0],
                    [1e30, -1e30, 0.5], [0.3, 0.3, 0.3]], dtype=np.float32)
    st = make_state(device, pts)
    grid = make_grid(device, (0.0, 0.0, 0.0), 0.5, (2, 2, 2))
    grid.update(st)
    assert grid.outside(pts) == 4
    keys = grid.download()["sorted_keys"]
    assert keys.max() < grid.ncells
    assert np.array_equal(np.sort(grid.keys_of(pts)), keys)
    # the far particle at x = -5 is clamped into cell x = 0: it is a candidate, not lost
    assert grid.cells_of(pts[1:2])[0].tolist() == [0, 0, 0]


@pytest.mark.parametrize("dims", [(7, 5, 3), (40, 30, 20), (90, 80, 40)])  # 1, 2, 3 digit passes
@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_sort_is_stable_permutation_and_tables_exact(device, dims, precision):
    rng = np.random.default_rng(5)
    n = 3000
    cell = 1.0 / max(dims)
    lo = (-0.3, -0.2, -0.1)
    # Many particles per cell in a few cells (ties), the rest spread out.
    pts = np.concatenate([rng.uniform(-0.4, 1.0, (n - 600, 3)),
                          np.repeat(rng.uniform(0, 0.6, (12, 3)), 50, axis=0)])
    ids = rng.permutation(n).astype(np.uint32)
    st = make_state(device, pts, ids, precision)
    grid = make_grid(device, lo, cell, dims, precision)
    assert grid.digit_passes == {(7, 5, 3): 1, (40, 30, 20): 2, (90, 80, 40): 3}[dims]
    before = {k: st.download(k) for k in ("position", "velocity", "tag", "id", "flags")}
    grid.update(st)
    tab = grid.download()
    perm, keys = tab["permutation"].astype(np.int64), tab["sorted_keys"]
    assert np.array_equal(np.sort(perm), np.arange(n))                      # a permutation
    host_keys = grid.keys_of(before["position"])
    assert np.array_equal(keys, host_keys[perm])
    assert np.all(np.diff(keys.astype(np.int64)) >= 0)                     # sorted
    sorted_ids = st.download("id")
    assert np.array_equal(sorted_ids, before["id"][perm])
    want = np.lexsort((before["id"], host_keys))                           # (key, id) order
    assert np.array_equal(perm, want)                                      # stable, ties by id
    for name, value in before.items():                                     # the reorder
        assert np.array_equal(st.download(name), value[perm]), name
    starts = np.searchsorted(keys, np.arange(grid.ncells + 1), side="left")
    assert np.array_equal(tab["cell_start"], starts)


def test_sorted_order_independent_of_history(device):
    """The order is a function of (position, id) only: shuffled copies sort the same."""
    rng = np.random.default_rng(6)
    pts = clustered_points(rng, 1200)
    ids = np.arange(len(pts), dtype=np.uint32)
    shuffle = rng.permutation(len(pts))
    a = make_state(device, pts, ids)
    b = make_state(device, pts[shuffle], ids[shuffle])
    grid = make_grid(device, LO, CELL, DIMS)
    results = []
    for st in (a, b):
        grid.update(st)
        results.append((st.download("id"), st.download("position"), grid.download()["cell_start"]))
    for x, y in zip(*results):
        assert np.array_equal(x, y)


def test_bitwise_deterministic_across_runs_and_work_group_sizes(device):
    rng = np.random.default_rng(7)
    pts = random_points(rng, 2500)
    ids = rng.permutation(len(pts)).astype(np.uint32)
    outputs = []
    for local_size in (None, 1, 16, 64, None):
        st = make_state(device, pts, ids)
        grid = make_grid(device, LO, CELL, DIMS, local_size=local_size)
        for _ in range(2):                 # a second update of sorted data, too
            grid.update(st)
        tab = grid.download()
        outputs.append([tab["sorted_keys"], tab["permutation"], tab["cell_start"]]
                       + [st.download(k).view(np.uint8)
                          for k in ("position", "velocity", "tag", "id")])
    for other in outputs[1:]:
        for x, y in zip(outputs[0], other):
            assert np.array_equal(x, y)


def test_chunking_does_not_change_the_result(device):
    """Radix chunks are a work split, not part of the answer."""
    rng = np.random.default_rng(8)
    pts = random_points(rng, 2000)
    got = []
    for chunk in (None, 1, 37, 5000):
        st = make_state(device, pts)
        grid = make_grid(device, LO, CELL, DIMS, chunk=chunk)
        grid.update(st)
        got.append(grid.download()["permutation"])
    for other in got[1:]:
        assert np.array_equal(got[0], other)


def test_empty_and_single_particle(device):
    for pts in (np.zeros((0, 3)), np.array([[0.2, 0.3, 0.4]])):
        st = make_state(device, pts)
        grid = make_grid(device, (0, 0, 0), 0.5, (2, 2, 2))
        grid.update(st)
        tab = grid.download()
        assert tab["cell_start"].tolist() == np.searchsorted(
            tab["sorted_keys"], np.arange(9)).tolist()
