import numpy as np
import pytest

from psom import NodeSetError
from psom.nodes import as_axis, chebyshev, equidistant, resolve_nodes


def test_equidistant_includes_borders():
    np.testing.assert_allclose(equidistant(5, 0.0, 2.0), [0.0, 0.5, 1.0, 1.5, 2.0])


@pytest.mark.parametrize("n", [2, 3, 4, 7, 10])
def test_chebyshev_nodes_are_zeros_of_T_n(n):
    x = chebyshev(n)
    assert np.all(np.diff(x) > 0)
    T = np.polynomial.chebyshev.Chebyshev.basis(n)
    np.testing.assert_allclose(T(x), 0.0, atol=1e-12)
    np.testing.assert_allclose(x, -x[::-1], atol=1e-15)  # symmetric


def test_chebyshev_maps_affinely():
    x = chebyshev(3, 10.0, 20.0)
    np.testing.assert_allclose(x, 15.0 + 5.0 * np.array([-np.sqrt(3) / 2, 0.0, np.sqrt(3) / 2]))


@pytest.mark.parametrize("bad", [[0.0], [0.0, 0.0, 1.0], [1.0, 0.5], [0.0, np.nan], [[0.0, 1.0]]])
def test_bad_axes_are_rejected(bad):
    with pytest.raises(NodeSetError):
        as_axis(bad)


@pytest.mark.parametrize("call", [lambda: equidistant(1), lambda: chebyshev(2.5),
                                  lambda: equidistant(3, 1.0, 0.0),
                                  lambda: chebyshev(3, 0, np.inf)])
def test_bad_counts_and_intervals(call):
    with pytest.raises(NodeSetError):
        call()


def test_resolve_nodes_checks_count_and_length():
    assert len(resolve_nodes("chebyshev", (3, 4))) == 2
    with pytest.raises(NodeSetError, match="2 node axes"):
        resolve_nodes([[0, 1], [0, 1]], (2, 2, 2))
    with pytest.raises(NodeSetError, match="has 2 nodes"):
        resolve_nodes([[0, 1], [0, 1]], (2, 3))
    with pytest.raises(NodeSetError, match="unknown node spacing"):
        resolve_nodes("gauss", (3,))
