import numpy as np
import pytest

da = pytest.importorskip("dask.array")
dask = pytest.importorskip("dask")
distributed = pytest.importorskip("distributed")

import psom.dask  # noqa: E402
from psom import ShapeError  # noqa: E402

FIELDS = ("x", "s", "w", "cost", "iterations", "converged", "extrapolated")


@pytest.fixture(scope="module")
def model(arm_model):
    return arm_model


@pytest.fixture(scope="module")
def queries(model):
    rng = np.random.default_rng(7)
    xy = model(rng.uniform([0.0, 0.3], [1.5, 2.0], (600, 2)))[:, 2:]
    X = np.c_[np.full((600, 2), np.nan), xy]
    X[::5] = np.c_[rng.uniform(0.0, 1.5, 120), np.full((120, 3), np.nan)]  # some mixed queries
    X[::5, 1] = rng.uniform(0.3, 2.0, 120)
    return X


def assert_equal_to_rounding(got, ref):
    """The same decisions; values equal to rounding. Chunks are other batches: the GEMMs
    that evaluate a query have other rows, so its values may differ in the last bits."""
    for name in ("x", "s", "w"):
        np.testing.assert_allclose(got[name], getattr(ref, name), rtol=1e-12, atol=1e-14)
    # the costs at the end are at the rounding level of s; compare their square roots
    np.testing.assert_allclose(np.sqrt(got["cost"]), np.sqrt(ref.cost), rtol=1e-9, atol=1e-12)
    for name in ("iterations", "converged", "extrapolated", "status"):
        if name in got:
            assert got[name].dtype == getattr(ref, name).dtype, name
            np.testing.assert_array_equal(got[name], getattr(ref, name))


def assert_lazy_equal(lazy, ref):
    assert_equal_to_rounding(dict(zip(FIELDS, dask.compute(*(getattr(lazy, f)
                                                              for f in FIELDS)))), ref)


def test_local_scheduler_equals_in_process(model, queries):
    ref = model.complete(queries, max_iter=30)
    assert_lazy_equal(psom.dask.complete(model, da.from_array(queries, chunks=(97, 2)),
                                        max_iter=30), ref)


def test_per_query_weights_are_chunked_like_x(model, queries):
    P = np.where(np.isnan(queries), 0.0, 1.0)
    ref = model.complete(queries, P)
    lazy = psom.dask.complete(model, da.from_array(queries, chunks=150),
                              da.from_array(P, chunks=70))
    assert_lazy_equal(lazy, ref)
    with pytest.warns(DeprecationWarning, match="metric="):
        old = psom.dask.complete(model, da.from_array(queries, chunks=150), weights=P)
    assert_lazy_equal(old, ref)


@pytest.mark.parametrize("chunks, workers", [(1, 1), (37, 3), (600, 2)])
def test_any_chunking_and_worker_count_equals_in_process(model, queries, chunks,
                                                          workers):
    """Equal to rounding (the same bits on one machine: each query searched on its own),
    same decisions."""
    X = queries[:120] if chunks == 1 else queries
    ref = model.complete(X)
    lazy = psom.dask.complete(model, da.from_array(X, chunks=(chunks, 4)))
    got = dict(zip(FIELDS + ("status",), dask.compute(
        *(getattr(lazy, f) for f in FIELDS + ("status",)), scheduler="threads",
        num_workers=workers)))
    assert_equal_to_rounding(got, ref)


def test_model_state_is_one_key_shared_by_every_chunk(model, queries):
    lazy = psom.dask.complete(model, da.from_array(queries, chunks=50))
    graph = dict(lazy.x.__dask_graph__())
    holders = [k for k, v in graph.items() if "weights" in repr(v) and "array(" in repr(v)]
    assert len(holders) == 1


def test_bad_shapes_are_rejected(model, queries):
    with pytest.raises(ShapeError, match=r"shape \(B, 4\)"):
        psom.dask.complete(model, da.zeros((10, 3)))
    with pytest.raises(ShapeError, match="metric"):
        psom.dask.complete(model, da.from_array(queries), np.ones((5, 4)))
    with pytest.raises(ValueError, match="max_iter"):
        psom.dask.complete(model, da.from_array(queries), max_iter=0)
    with pytest.raises(psom.OptionError, match="s0"):
        psom.dask.complete(model, da.from_array(queries), s0=np.zeros(2))


def test_per_call_options_of_complete_pass_through(model, queries):
    ref = model.complete(queries[:100], restarts=2)
    lazy = psom.dask.complete(model, da.from_array(queries[:100], chunks=40), restarts=2)
    assert_lazy_equal(lazy, ref)


@pytest.mark.slow  # starts a local cluster of two worker processes: about 10 s
def test_two_worker_processes_equal_in_process(model, queries):
    ref = model.complete(queries)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        lazy = psom.dask.complete(model, da.from_array(queries, chunks=100))
        got = client.compute([getattr(lazy, f) for f in FIELDS], sync=True)
        rebuilt = client.run(lambda: len(psom.dask._MODELS))
    assert_equal_to_rounding(dict(zip(FIELDS, got)), ref)
    # each worker process that ran chunks rebuilt the model from its state exactly once
    assert sum(rebuilt.values()) >= 1 and max(rebuilt.values()) == 1


class _CountingBar:
    def __init__(self):
        self.total, self.done = None, 0

    def __call__(self, total, **kwargs):
        self.total = total
        return self

    def update(self, n=1):
        self.done += n

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        pass


def test_progress_runs_now_and_counts_every_chunk(model, queries, monkeypatch):
    import psom._progress

    bar = _CountingBar()
    monkeypatch.setattr(psom._progress, "progress_bar", bar)
    ref = model.complete(queries)
    lazy = psom.dask.complete(model, da.from_array(queries, chunks=100), progress=True)
    assert bar.total == bar.done == 6
    # persisted: the graph holds the finished chunks, no completion task is left to run
    blocks = [v for k, v in dict(lazy.cost.__dask_graph__()).items()
              if k[0].startswith("_complete_block")]
    assert len(blocks) == 6 and all(isinstance(b, np.ndarray) for b in blocks)
    assert_lazy_equal(lazy, ref)


def test_progress_on_a_distributed_client(model, queries, monkeypatch):
    import psom._progress

    bar = _CountingBar()
    monkeypatch.setattr(psom._progress, "progress_bar", bar)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        lazy = psom.dask.complete(model, da.from_array(queries, chunks=150), progress=True)
        assert bar.total == bar.done == 4
        got = client.compute(lazy.x, sync=True)
    np.testing.assert_allclose(got, model.complete(queries).x, rtol=1e-12, atol=1e-14)
