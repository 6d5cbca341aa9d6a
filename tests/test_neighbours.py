"""Neighbour search: the cell-linked list ("grid") and the all-pairs search ("direct") against a
brute-force numpy reference. Neighbours are the b != a with |x_a - x_b| <= radius.

The comparisons are exact (identical CSR arrays): both searches and the reference test the same
float64 expression d0*d0 + d1*d1 <= radius*radius. Where pairs lie exactly at the radius, the
coordinates are dyadic (multiples of a power of two), so every distance is computed exactly and
"exactly at the radius" is well defined whatever the rounding mode or fused multiply-add.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sphlab.neighbours import _CELL_MARGIN, SEARCH_METHODS, CellGrid, neighbour_lists

METHODS = ("direct", "grid")


def brute_force(x: np.ndarray, radius: float, dim: int = 2):
    """CSR (start, index) of all pairs with |x_a - x_b| <= radius, a != b, by all-pairs numpy
    (the squared distance summed in component order, as the search sums it)."""
    x = np.asarray(x, dtype=np.float64).reshape(-1, dim)
    r2 = np.zeros((len(x), len(x)))
    for d in range(dim):
        r2 = r2 + (x[:, None, d] - x[None, :, d]) ** 2
    close = r2 <= radius * radius
    np.fill_diagonal(close, False)
    rows, cols = np.nonzero(close)  # row-major: rows ascending, columns ascending in each row
    start = np.zeros(len(x) + 1, dtype=np.int64)
    np.cumsum(np.bincount(rows, minlength=len(x)), out=start[1:])
    return start, cols.astype(np.int64)


def assert_matches_brute_force(x, radius, dim=2):
    want_start, want_index = brute_force(x, radius, dim)
    for method in METHODS:
        start, index = neighbour_lists(np.asarray(x, dtype=np.float64).reshape(-1, dim), radius, method)
        assert start.dtype == np.int64 and index.dtype == np.int64
        np.testing.assert_array_equal(start, want_start, err_msg=method)
        np.testing.assert_array_equal(index, want_index, err_msg=method)
    return want_start, want_index


# -- random point sets ----------------------------------------------------------------------------

@pytest.mark.parametrize("seed", range(5))
def test_uniform_random(seed):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-3.0, 7.0, size=(400, 2))
    start, _ = assert_matches_brute_force(x, 0.6)
    assert start[-1] > 400  # a meaningful test: ~ pi 0.6^2 400 / 100 = 4.5 neighbours each


@pytest.mark.parametrize("seed", range(3))
def test_uniform_random_3d(seed):
    """The same search in 3D: cubic cells, the block of 5 x 5 x 5 walked row by row."""
    rng = np.random.default_rng(50 + seed)
    x = rng.uniform(-1.0, 3.0, size=(600, 3))
    x[:40] = rng.normal(scale=0.02, size=(40, 3))  # a dense cluster too: many in one cell
    start, _ = assert_matches_brute_force(x, 0.5, dim=3)
    assert start[-1] > 2000  # ~ 4/3 pi 0.5^3 600 / 64 = 4.9 neighbours each, and the cluster


@pytest.mark.parametrize("seed", range(5))
def test_clustered_and_far_apart(seed):
    rng = np.random.default_rng(100 + seed)
    centres = np.array([[0.0, 0.0], [0.3, 0.1], [250.0, -40.0], [-1e3, 3e2]])
    blobs = [c + rng.normal(scale=s, size=(n, 2))
             for c, s, n in zip(centres, (0.05, 1e-6, 0.2, 0.5), (120, 40, 100, 60))]
    x = np.concatenate(blobs + [np.repeat(rng.uniform(-5, 5, size=(1, 2)), 5, axis=0)])  # duplicates
    start, index = assert_matches_brute_force(x, 0.25)
    # the five coincident points (the last five) are each other's neighbours
    n = len(x)
    for a in range(n - 5, n):
        assert set(range(n - 5, n)) - {a} <= set(index[start[a]:start[a + 1]].tolist())


def test_far_apart_points_need_no_huge_grid():
    # a box of 1e3 x 1e3 with radius 1e-3 would be 1e12 cells at one cell per radius
    x = np.array([[0.0, 0.0], [1e3, 1e3], [1e3, 1e3 + 1e-4], [1e3 + 2e-3, 1e3]])
    start, index = assert_matches_brute_force(x, 1e-3)
    np.testing.assert_array_equal(start, [0, 0, 1, 2, 2])
    np.testing.assert_array_equal(index, [2, 1])


# -- ties at the support radius -------------------------------------------------------------------

# Gauss circle problem: lattice points (i, j) with i^2 + j^2 <= k^2, the centre included.
GAUSS_CIRCLE = {1: 5, 2: 13, 3: 29, 5: 81}


@pytest.mark.parametrize("k", sorted(GAUSS_CIRCLE))
@pytest.mark.parametrize("spacing", [0.125, 1.0, 4.0])
def test_lattice_radius_multiple_of_spacing(k, spacing):
    n = 16
    i = np.arange(n) * spacing
    xx, yy = np.meshgrid(i, i)
    x = np.column_stack([xx.ravel(), yy.ravel()]) + 3.0 * spacing  # dyadic offset: still exact
    radius = k * spacing
    start, _ = assert_matches_brute_force(x, radius)
    counts = np.diff(start).reshape(n, n)
    # every particle at least k from the lattice edge sees the whole disc, boundary included:
    # exactly N(k) - 1 neighbours (k = 5 includes the (3, 4) pairs at exactly the radius)
    assert np.all(counts[k:n - k, k:n - k] == GAUSS_CIRCLE[k] - 1)
    assert counts[0, 0] == sum(1 for a in range(k + 1) for b in range(k + 1)
                               if a * a + b * b <= k * k) - 1  # a corner sees a quarter disc


@pytest.mark.parametrize("radius", [0.25, 0.5, 1.0])
def test_particles_on_cell_edges(radius):
    cell = radius * _CELL_MARGIN  # the grid's cell size: edges at origin + m * cell
    m = np.arange(-2, 9, dtype=np.float64)
    on_edges = np.array([(a, b) for a in m * cell for b in m * cell])
    # multiples of the (dyadic) radius: pairs at exactly the radius that straddle cell edges
    at_radius = np.array([(a, b) for a in m * radius for b in (0.0, radius, 3 * radius)])
    # one ulp either side of the edges
    nudged = np.concatenate([np.nextafter(on_edges[::3], np.inf), np.nextafter(on_edges[1::3], -np.inf)])
    x = np.concatenate([on_edges, at_radius, nudged])
    start, _ = assert_matches_brute_force(x, radius)
    assert start[-1] > 0


# -- small and degenerate inputs -------------------------------------------------------------------

@pytest.mark.parametrize("method", METHODS)
def test_empty_input(method):
    start, index = neighbour_lists(np.zeros((0, 2)), 1.0, method)
    np.testing.assert_array_equal(start, [0])
    assert index.shape == (0,)


@pytest.mark.parametrize("method", METHODS)
def test_single_particle(method):
    start, index = neighbour_lists(np.array([[0.3, -2.0]]), 1.0, method)
    np.testing.assert_array_equal(start, [0, 0])  # a particle is not its own neighbour
    assert index.shape == (0,)


@pytest.mark.parametrize("method", METHODS)
def test_two_particles_exactly_at_radius(method):
    x = np.array([[0.0, 0.0], [0.75, 1.0]])  # distance exactly 1.25 (dyadic 3-4-5 triangle)
    start, index = neighbour_lists(x, 1.25, method)
    np.testing.assert_array_equal(start, [0, 1, 2])
    np.testing.assert_array_equal(index, [1, 0])
    start, index = neighbour_lists(x, np.nextafter(1.25, 0.0), method)  # one ulp less: none
    np.testing.assert_array_equal(start, [0, 0, 0])


def test_unknown_method_is_a_clear_error():
    with pytest.raises(ValueError) as info:
        CellGrid.for_box([0.0, 0.0], [1.0, 1.0], 0.1, 10, method="octree")
    message = str(info.value)
    assert "'octree'" in message and all(m in message for m in SEARCH_METHODS)
    with pytest.raises(ValueError, match="octree"):
        neighbour_lists(np.zeros((3, 2)), 0.1, "octree")


@pytest.mark.parametrize("radius", [0.0, -1.0, float("nan")])
def test_non_positive_radius_is_an_error(radius):
    with pytest.raises(ValueError, match="radius"):
        neighbour_lists(np.zeros((3, 2)), radius, "grid")


# -- property test -------------------------------------------------------------------------------

coordinate = st.one_of(
    st.floats(min_value=-100.0, max_value=100.0, allow_nan=False, allow_infinity=False),
    st.integers(min_value=-64, max_value=64).map(lambda i: i * 0.25),  # dyadic: exact ties
)


@settings(max_examples=150, deadline=None)
@given(points=st.lists(st.tuples(coordinate, coordinate), min_size=0, max_size=60),
       radius=st.one_of(st.floats(min_value=1e-3, max_value=50.0),
                        st.integers(min_value=1, max_value=16).map(lambda k: k * 0.25)))
def test_property_grid_equals_direct_equals_brute_force(points, radius):
    x = np.array(points, dtype=np.float64).reshape(-1, 2)
    assert_matches_brute_force(x, radius)
