"""One query through ``PSOM.complete``: the quick path (options validated once, the prepared
search kept per set of known components) gives exactly the general path's answer, and every
input the general path refuses is still refused with its typed error."""

import pickle

import numpy as np
import pytest

from planar_arm import arm
from psom import PSOM, LocalPSOM, Status
from psom.errors import DTypeError, MetricError, NonFiniteError, OptionError, ShapeError


@pytest.fixture()
def model():
    # (a fresh model per test: the quick path keeps its cache in the model's weight state)
    return PSOM.from_function(arm, [(0.0, 1.5), (0.3, 2.0)], (4, 4), spacing="chebyshev",
                              names=["q1", "q2", "x", "y"])


def general(model, x, **options):
    """The general path: the explicit default metric is the same search, but not the quick
    path (which takes metric=None only)."""
    known = ~np.isnan(np.asarray(x, float))
    metric = np.where(known, model.metric_weights, 0.0)
    return model.complete(x, metric, **options)


def assert_same(a, b):
    for f in a.field_names:
        va, vb = getattr(a, f), getattr(b, f)
        assert type(va) is type(vb), f
        np.testing.assert_array_equal(va, vb, err_msg=f)  # the same bits
    assert a.names == b.names
    np.testing.assert_array_equal(a.error, b.error)


def queries(model, count, seed=0):
    rng = np.random.default_rng(seed)
    q = rng.uniform([0.0, 0.3], [1.5, 2.0], (count, 2))
    X = np.column_stack([q, arm(q)])
    X[:, :2] = np.nan  # inverse kinematics: (x, y) given
    return X


def test_quick_path_is_taken_and_equals_the_general_path(model):
    X = queries(model, 40)
    for x in X:
        assert_same(model.complete(x), general(model, x))
    assert model._state.singles  # (the quick path ran)
    # forward queries, other known sets and options: their own cache entries
    fwd = np.array([0.4, 1.1, np.nan, np.nan])
    assert_same(model.complete(fwd), general(model, fwd))
    assert_same(model.complete(X[0], xtol=1e-6, max_iter=7),
                general(model, X[0], xtol=1e-6, max_iter=7))
    # a list is read like the array
    assert_same(model.complete(X[1].tolist()), general(model, X[1]))


def test_single_equals_its_batch_row(model):
    X = queries(model, 30, seed=1)
    batch = model.complete(X)
    for b, x in enumerate(X):
        one = model.complete(x)
        np.testing.assert_allclose(one.x, batch.x[b], rtol=1e-12, atol=1e-14)
        assert one.status == batch.status[b]


def test_after_as_many_calls_as_nodes_the_start_table_changes_nothing(model):
    X = queries(model, 3 * model.flat_weights.shape[0], seed=2)
    first = [model.complete(x) for x in X[:5]]
    for x in X[5:]:
        model.complete(x)
    entry = next(iter(model._state.singles.values()))
    assert entry.prepared.start_table  # prepared again with the table
    for x, r in zip(X[:5], first):
        assert_same(model.complete(x), r)


def test_nearest_is_retried_as_in_the_general_path(model):
    far = np.array([np.nan, np.nan, 5.0, 5.0])  # out of the arm's reach
    quick, slow = model.complete(far), general(model, far)
    assert quick.status == Status.NEAREST
    assert quick.starts > 1
    assert_same(quick, slow)
    assert_same(model.complete(far, retries=0), general(model, far, retries=0))
    assert model.complete(far, retries=0).starts == 1


def test_bad_input_keeps_its_typed_error_on_every_call(model):
    x = queries(model, 1)[0]
    model.complete(x, max_iter=1)
    for _ in range(2):  # also once the valid options are cached
        with pytest.raises(OptionError, match="max_iter"):
            model.complete(x, max_iter=True)  # 1 == True, but a bool is refused
        with pytest.raises(OptionError, match="xtol"):
            model.complete(x, xtol=-1.0)
        with pytest.raises(OptionError):
            model.complete(x, no_such_option=1)
        with pytest.raises(NonFiniteError):
            model.complete(np.array([np.nan, np.nan, np.inf, 0.5]))
        with pytest.raises(MetricError):
            model.complete(np.full(4, np.nan))
        with pytest.raises(ShapeError):
            model.complete(np.array([np.nan, 0.5, 0.5]))
        with pytest.raises(DTypeError):
            model.complete(["a", "b", "c", "d"])
    # unhashable option values take the general path (and its checks)
    with pytest.raises(OptionError):
        model.complete(x, max_iter=[3])


def test_answers_follow_new_weights(model):
    x = queries(model, 1)[0]
    before = model.complete(x)
    model.set_weights(model.weights * 1.5)
    after = model.complete(x)
    assert_same(after, general(model, x))
    assert not np.array_equal(before.x, after.x)


def test_error_bar_and_pickling(model):
    x = queries(model, 1)[0]
    r = model.complete(x)
    assert r.error.shape == (4,)
    assert np.all(r.error[2:] == 0.0)  # given components: no error
    copy = pickle.loads(pickle.dumps(model.complete(x)))  # the deferred error resolved
    np.testing.assert_array_equal(copy.error, r.error)


def test_models_with_their_own_search_take_the_general_path():
    full = PSOM.from_function(arm, [(0.0, 1.5), (0.3, 2.0)], (6, 6),
                              names=["q1", "q2", "x", "y"])
    local = LocalPSOM(full.weights, full.nodes, subgrid=3, names=full.names)
    x = np.array([np.nan, np.nan, *arm(np.array([[0.7, 1.1]]))[0]])
    r = local.complete(x)
    assert not local._state.singles
    assert_same(r, general(local, x))
