import numpy as np
import pytest

from psom import PSOM
from psom.errors import PSOMError
from psom.multistart import _restart_sequence
from psom._search import SearchOptions, Status

# Fig. 5.10 / 6.1: the middle reference vectors of a straight 4-node line shifted in
# opposite directions past the vertical tangent -> an S-curve with three branches.
S_CURVE = [[0.0, 0.0], [2.0, 1.0], [1.0, 2.0], [3.0, 3.0]]


def _queries(x1):
    return np.c_[x1, np.full(len(x1), np.nan)]


@pytest.mark.parametrize("border_shift", [True, False])
def test_single_start_is_trapped_and_multistart_completes_every_input(border_shift):
    curve = PSOM(S_CURVE)
    X = _queries(np.linspace(0.0, 3.0, 31))
    single = curve.complete(X, border_shift=border_shift, retries=0)  # one start each
    assert np.sum(single.cost > 1e-4) >= 6  # trapped near the turning points
    multi = curve.complete(X, restarts=3, border_shift=border_shift)
    assert multi.converged.all()
    assert multi.cost.max() < 1e-10
    np.testing.assert_allclose(multi.x[:, 0], X[:, 0])
    np.testing.assert_allclose(curve(multi.s)[:, 0], X[:, 0], atol=1e-5)
    # only trapped queries re-ran: the others kept their single-start iteration counts
    ok = single.cost <= 1e-6
    np.testing.assert_array_equal(multi.iterations[ok], single.iterations[ok])


def test_restart_sequence_tries_the_unshifted_border_node_and_skips_repeats():
    # Eq. 5.2 shifts the border nodes of this 4-node grid exactly onto the inner nodes, so
    # the shifted starts alone are {inner nodes}; the unshifted border nodes must follow.
    curve = PSOM(S_CURVE)
    X = _queries([0.2])  # nearest node w1 (border), then w3, w2, w4
    X, P, _ = curve.query_arrays(X, None)
    opts = SearchOptions().validate()
    first = curve.ranked_starts(X, P, 0, opts)
    seq, valid = _restart_sequence(curve, X, P, None, opts, 5)
    a = curve.nodes[0]
    np.testing.assert_allclose(first[:, 0], [a[1]])  # w1 shifted onto the node of w2
    # then: w1 itself, w3; w2 (the first start's node) and w4 shifted (w3's node) are
    # skipped as repeats; w4 itself
    np.testing.assert_allclose(seq[0, valid[0], 0], [a[0], a[2], a[3]])
    assert valid[0].sum() == 3


def test_warm_start_is_tried_first():
    curve = PSOM(S_CURVE)
    # x1 = 1.5 has three solutions; s0 on the right branch keeps that one
    r = curve.complete([1.5, np.nan], s0=[0.8], restarts=2)
    assert r.converged and r.s[0] > 0.5


def test_no_satisfying_solution_returns_best_unconverged():
    curve = PSOM(S_CURVE)
    r = curve.complete([10.0, 1.0], metric=[1.0, 1.0], restarts=3, margin=0.0)
    # converged is the kept search's own flag (issue 22): the fate is in the status
    assert r.status == Status.NEAREST and r.starts == 4
    assert r.cost > 1.0


def test_solutions_finds_three_branches_where_three_exist():
    curve = PSOM(S_CURVE)
    sols = curve.solutions(_queries([1.5, 0.5]))
    assert len(sols[0]) == 3 and len(sols[1]) == 1
    assert np.all(sols[0].cost < 1e-6)
    s = np.sort(sols[0].s[:, 0])
    assert np.all(np.diff(s) > 0.3)  # distinct, duplicates merged
    assert len(curve.solutions([1.5, np.nan], max_solutions=2)) == 2


def test_bad_input():
    curve = PSOM(S_CURVE)
    with pytest.raises(PSOMError, match="restarts"):
        curve.complete([1.0, np.nan], restarts=-1)
    with pytest.raises(PSOMError, match="max_solutions"):
        curve.solutions([1.0, np.nan], max_solutions=0)
