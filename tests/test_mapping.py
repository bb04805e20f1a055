"""Prepared mappings (psom.Mapping): same answers as complete, one prepared state per weights."""

import warnings

import numpy as np
import pytest

import psom
from psom import CompletionError, ConvergenceWarning, Mapping, PSOM, Status
from psom.errors import NameMismatchError
from planar_arm import arm


@pytest.fixture
def model():
    return PSOM.from_function(arm, [(0.2, 1.4), (0.5, 2.0)], [5, 5], spacing="chebyshev",
                              names=["q1", "q2", "x", "y"])


def queries(n, seed=0):
    rng = np.random.default_rng(seed)
    q = np.stack([rng.uniform(0.3, 1.3, n), rng.uniform(0.6, 1.9, n)], axis=1)
    return q, arm(q)


def test_mapping_answers_what_complete_answers(model):
    q, xy = queries(300)
    ik = model.mapping(["x", "y"], ["q2", "q1", "x"])
    assert isinstance(ik, Mapping)
    values, result = ik(xy, full_output=True)
    want = model.complete(np.c_[np.full((300, 2), np.nan), xy])
    np.testing.assert_array_equal(values, want.x[:, [1, 0, 2]])
    for field in want.field_names:
        np.testing.assert_array_equal(getattr(result, field), getattr(want, field))
    np.testing.assert_allclose(values[:, [1, 0]], q, atol=1e-3)
    assert values.flags["C_CONTIGUOUS"]
    single, one = ik(xy[7], full_output=True)
    np.testing.assert_array_equal(single, values[7])
    assert single.shape == (3,) and one.status is Status.MATCHED
    # to rounding, not bit for bit: the batch's arithmetic may be grouped otherwise (BLAS
    # blocking, another CPU); the cost of an exact match is itself rounding (~1e-17), so
    # it is compared on the scale of the query's own cost (sum_k p_k x_k^2 ~ 1, times the
    # relative precision of the residual, ~1e-8 x 1e-16)
    np.testing.assert_allclose(float(one.cost), result.cost[7], rtol=1e-6, atol=1e-22)
    np.testing.assert_allclose(one.s, result.s[7], rtol=1e-12, atol=1e-14)


def test_inputs_in_any_order(model):
    _, xy = queries(50, seed=1)
    forward = model.mapping(["x", "y"], ["q1", "q2"])(xy)
    backward = model.mapping(["y", "x"], ["q1", "q2"])(xy[:, ::-1])
    np.testing.assert_array_equal(backward, forward)


def test_mapping_follows_the_weights_when_they_change(model):
    q, xy = queries(40, seed=2)
    ik = model.mapping(["x", "y"], ["q1", "q2"])
    before = ik(xy)
    # learning moves every reference vector: the mapping must answer for the new weights
    model.adapt(np.c_[q, 1.1 * xy], rate=0.5)
    fresh = model.mapping(["x", "y"], ["q1", "q2"])
    np.testing.assert_array_equal(ik(xy), fresh(xy))
    assert not np.array_equal(ik(xy), before)


def test_threads_and_batches_change_an_answer_by_rounding_only(model):
    _, xy = queries(5000, seed=3)
    one = model.mapping(["x", "y"], ["q1", "q2"], workers=1)(xy)
    every = model.mapping(["x", "y"], ["q1", "q2"])(xy)  # default: all cores
    two = model.mapping(["x", "y"], ["q1", "q2"], workers=2)(xy)
    np.testing.assert_allclose(every, one, rtol=1e-12, atol=1e-14)
    np.testing.assert_array_equal(two, every)  # the same batch and threads: the same bits
    ik = model.mapping(["x", "y"], ["q1", "q2"])
    singles = np.array([ik(v) for v in xy[:20]])
    np.testing.assert_allclose(singles, one[:20], rtol=1e-12, atol=1e-14)


def test_status_counts_warn_and_strict_raises(model):
    _, xy = queries(3, seed=4)
    xy[0] = [5.0, 0.0]  # out of reach
    ik = model.mapping(["x", "y"], ["q1", "q2"])
    with pytest.warns(ConvergenceWarning, match="1 of 3 queries did not match .1 NEAREST"):
        ik(xy)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        values, result = ik(xy, full_output=True)
    assert list(result.status) == [Status.NEAREST, Status.MATCHED, Status.MATCHED]
    with pytest.raises(CompletionError, match="1 NEAREST"):
        model.mapping(["x", "y"], ["q1", "q2"], strict=True)(xy)


def test_unmatched_queries_are_reported_from_the_one_pass(model, monkeypatch):
    # the statuses come back with the values: a batch with some unmatched queries is not
    # searched a second time for its report (that doubled the cost of such a batch)
    _, xy = queries(200, seed=7)
    xy[::50] = [5.0, 0.0]  # out of reach: NEAREST
    ik = model.mapping(["x", "y"], ["q1", "q2"])
    values, result = ik(xy, full_output=True)
    assert list(np.flatnonzero(result.status)) == [0, 50, 100, 150]
    prepared, _ = ik.prepared()

    def searched_again(*args, **kwargs):
        raise AssertionError("the batch was searched a second time")

    monkeypatch.setattr(type(prepared), "run", searched_again)
    with pytest.warns(ConvergenceWarning, match="4 of 200 queries did not match .4 NEAREST"):
        got = ik(xy)
    np.testing.assert_array_equal(got, values)
    with pytest.warns(ConvergenceWarning, match="1 of 1 queries did not match .1 NEAREST"):
        np.testing.assert_array_equal(ik(xy[50]), values[50])
    strict = model.mapping(["x", "y"], ["q1", "q2"], strict=True)
    with pytest.raises(CompletionError, match="4 of 200 queries did not match .4 NEAREST"):
        strict(xy)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_array_equal(ik(xy[1:50]), values[1:50])  # all matched: no report


def test_local_psom_mappings_run_its_own_search():
    local = psom.LocalPSOM.from_function(arm, [(0.2, 1.4), (0.5, 2.0)], [7, 7], subgrid=3,
                                         names=["q1", "q2", "x", "y"])
    q, xy = queries(30, seed=5)
    got = local.mapping(["x", "y"], ["q1", "q2"])(xy)
    want = local.complete(np.c_[np.full((30, 2), np.nan), xy]).x[:, :2]
    np.testing.assert_array_equal(got, want)


def test_options_and_components_are_checked_once(model):
    with pytest.raises(NameMismatchError, match="more than once"):
        model.mapping(["x", "x"], ["q1"])
    with pytest.raises(ValueError, match="max_iter"):
        model.mapping(["x", "y"], ["q1"], max_iter=0)
    bounded = model.mapping(["x", "y"], ["q1", "q2"], bounds={"q1": (0.2, 0.5)})
    _, xy = queries(10, seed=6)
    values, result = bounded(xy, full_output=True)
    assert np.all(values[:, 0] <= 0.5) and np.any(result.status == Status.NEAREST)


def test_a_single_query_on_the_prepared_path_keeps_every_check(model):
    # the control loop's call (one float64 query, the weights seen before) is one compiled
    # call: it must answer as the batch does, follow new weights, and keep every error
    q, xy = queries(20, seed=8)
    ik = model.mapping(["y", "x"], ["q2", "x", "q1"])
    batch = ik(xy[:, ::-1])
    for b in range(3):  # the first call prepares, the later ones take the fast path
        np.testing.assert_allclose(ik(np.ascontiguousarray(xy[b, ::-1])), batch[b],
                                   rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(ik(xy[3, ::-1]), batch[3], rtol=1e-12, atol=1e-14)  # strided
    for bad in (np.nan, np.inf):
        with pytest.raises(psom.errors.NonFiniteError, match="NaN or infinity"):
            ik(np.array([bad, 1.0]))
    with pytest.raises(psom.errors.ShapeError, match=r"\(2,\)"):
        ik(np.array([1.0, 1.0, 1.0]))
    with pytest.warns(ConvergenceWarning, match="1 of 1 queries did not match .1 NEAREST") \
            as caught:
        ik(np.array([0.0, 5.0]))
    assert caught[0].filename == __file__  # the warning names the caller's line
    with pytest.raises(CompletionError, match="1 NEAREST"):
        model.mapping(["y", "x"], ["q1"], strict=True)(np.array([0.0, 5.0]))
    model.adapt(np.c_[q, 1.1 * xy], rate=0.5)
    fresh = model.mapping(["y", "x"], ["q2", "x", "q1"])
    np.testing.assert_array_equal(ik(xy[0, ::-1].copy()), fresh(xy[0, ::-1].copy()))
    assert not np.allclose(ik(xy[0, ::-1].copy()), batch[0], rtol=1e-6, atol=0)
