"""Grid navigation: straight-segment checks against dense sampling, and routes."""

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np

from viscover_ros.core.grid import FREE, OccupancyGrid, OCCUPIED
from viscover_ros.core.navigation import Navigator, route_length

ORIGIN = (-3.1, 2.3)
RES = 0.7


def _grid(seed, shape=(12, 10), p_occ=0.2):
    rng = np.random.default_rng(seed)
    cells = np.where(rng.random(shape) < p_occ, OCCUPIED, FREE).astype(np.int8)
    return OccupancyGrid(cells, ORIGIN, RES)


def _touched(occ, a, b, n=4000):
    """Return the cells a dense sampling of the segment a -> b passes through (plain)."""
    u = np.linspace(0.0, 1.0, n)[:, None]
    pts = np.asarray(a) + u * (np.asarray(b) - np.asarray(a))
    return np.unique(occ.cell_of(pts), axis=0)


xy = st.tuples(st.floats(ORIGIN[0] - 1, ORIGIN[0] + 12 * RES + 1),
               st.floats(ORIGIN[1] - 1, ORIGIN[1] + 10 * RES + 1))


@settings(max_examples=400, deadline=None)
@given(st.integers(0, 2**16), xy, xy)
def test_segment_free_agrees_with_dense_sampling(seed, a, b):
    occ = _grid(seed)
    nav = Navigator(occ)
    cells = _touched(occ, a, b)
    sampled_free = bool(occ.is_free(cells).all())
    free = nav.segment_free(a, b)
    if free:
        # nothing the segment passes through is blocked
        assert sampled_free
    elif sampled_free:
        # blocked only by a cell the samples step over: one the segment touches at a corner
        # (SPEC: no corner cutting) or crosses for less than the sampling step
        u = nav.first_blocked(a, b)
        assert u is not None and 0.0 <= u <= 1.0
        p = np.asarray(a) + u * (np.asarray(b) - np.asarray(a))
        near = occ.cell_of(p + np.array([[0, 0], [1e-9, 0], [-1e-9, 0], [0, 1e-9],
                                          [0, -1e-9], [1e-9, 1e-9], [-1e-9, -1e-9],
                                          [1e-9, -1e-9], [-1e-9, 1e-9]]))
        assert not occ.is_free(near).all()


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**16), xy, xy)
def test_first_blocked_is_where_the_segment_first_meets_a_blocked_cell(seed, a, b):
    occ = _grid(seed)
    nav = Navigator(occ)
    u = nav.first_blocked(a, b)
    if u is None:
        return
    a, b = np.asarray(a), np.asarray(b)
    # the part before u is free (sampled strictly before u)
    if u > 1e-6:
        cells = _touched(occ, a, a + (u - 1e-6) * (b - a))
        assert occ.is_free(cells).all()


def test_routes_stay_on_free_cells_and_are_no_longer_than_the_grid_path():
    for seed in range(20):
        occ = _grid(seed, p_occ=0.25)
        nav = Navigator(occ)
        free = np.argwhere(occ.free)
        rng = np.random.default_rng(seed)
        for _ in range(5):
            a, b = (occ.cell_centre(free[k]) for k in rng.choice(len(free), 2, replace=False))
            route = nav.route(a, b)
            same = nav.labels[tuple(occ.cell_of(a))] == nav.labels[tuple(occ.cell_of(b))]
            if not same:
                assert route is None
                continue
            assert route is not None
            assert np.allclose(route[0], a) and np.allclose(route[-1], b)
            for p, q in zip(route[:-1], route[1:]):
                assert nav.segment_free(p, q)
            grid_length = nav.distances(a)[tuple(occ.cell_of(b))]
            assert route_length(route) <= grid_length + 1e-9
            assert route_length(route) >= np.linalg.norm(b - a) - 1e-9


def test_corner_cutting_is_refused():
    cells = np.full((2, 2), FREE, dtype=np.int8)
    cells[1, 0] = OCCUPIED
    nav = Navigator(OccupancyGrid(cells, (0.0, 0.0), 1.0))
    # from (0.5, 0.5) to (1.5, 1.5) passes exactly through the corner (1, 1), beside (1, 0)
    assert not nav.segment_free((0.5, 0.5), (1.5, 1.5))
    route = nav.route((0.5, 0.5), (1.5, 1.5))
    assert route is not None and len(route) == 3  # around, through cell (0, 1)
    assert np.allclose(route[1], (0.5, 1.5))


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000), st.lists(st.tuples(st.integers(0, 119), st.sampled_from(
    [0.5, 2.0, 4.5, 9.0, np.inf])), min_size=1, max_size=25))
def test_cached_distances_are_those_of_a_fresh_search(seed, asks):
    """Whatever the order of sources and limits (a hit, a longer or shorter limit than the one
    cached, an eviction), distances() gives what a fresh Navigator computes."""
    occ = _grid(seed)
    nav = Navigator(occ)
    nav._cache_size = 3  # evictions too
    free = np.argwhere(occ.free)
    for k, limit in asks:
        i, j = free[k % len(free)]
        xy = np.array(occ.cell_centre((i, j))) + 0.1
        got = nav.distances(xy, limit)
        want = Navigator(occ).distances(xy, limit)
        assert np.array_equal(got, want)
        got[0, 0] = -1.0  # the caller's copy: the cache is not changed
        assert np.array_equal(nav.distances(xy, limit), want)
