"""A model shared between threads: completions see one set of weights, no update is lost."""

import itertools
import threading

import numpy as np
import pytest

from psom import PSOM


@pytest.fixture(params=["numpy", "compiled"])
def engine(request):
    if request.param == "compiled":
        pytest.importorskip("numba")
    return request.param


def _model():
    return PSOM.from_function(lambda q: np.c_[np.sin(2 * q), q ** 2], [(0.0, 1.5)], [6])


def _queries(n=40):
    q = np.linspace(0.05, 1.45, n)
    return np.c_[np.full(n, np.nan), np.sin(2 * q), q ** 2]


def test_completions_during_adaptation_each_see_one_set_of_weights(engine):
    model = _model()
    X = _queries()
    rng = np.random.default_rng(0)
    states = [model.weights]
    results = []
    stop = threading.Event()

    def complete_until_stopped():
        while not stop.is_set():
            results.append(model.complete(X, engine=engine))

    worker = threading.Thread(target=complete_until_stopped)
    worker.start()
    try:
        for _ in range(25):
            q = rng.uniform(0.0, 1.5, 8)
            model.adapt(np.c_[q, np.sin(2 * q) + 0.05, q ** 2], [1.0, 0.0, 0.0], rate=0.3,
                        engine=engine)
            states.append(model.weights)
    finally:
        stop.set()
        worker.join()
    assert results
    # every answer given while the weights changed is the answer of one of the weight sets
    answers = [PSOM(W, model.nodes, domain=model.domain).complete(X, engine=engine).s
               for W in states]
    for r in results:
        assert any(np.array_equal(r.s, a) for a in answers)
    # and the idle model answers as a fresh model with its final weights
    np.testing.assert_array_equal(model.complete(X, engine=engine).s, answers[-1])


def test_concurrent_adaptations_lose_no_update(engine):
    base = _model()
    examples = [np.array([[q, np.sin(2 * q) + 0.1, q ** 2]]) for q in (0.3, 0.8, 1.2)]
    model = PSOM(base.weights, base.nodes, domain=base.domain)
    barrier = threading.Barrier(len(examples))

    def adapt(x):
        barrier.wait()
        model.adapt(x, [1.0, 0.0, 0.0], rate=0.5, engine=engine)

    threads = [threading.Thread(target=adapt, args=(x,)) for x in examples]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    sequential = []
    for order in itertools.permutations(examples):
        ref = PSOM(base.weights, base.nodes, domain=base.domain)
        for x in order:
            ref.adapt(x, [1.0, 0.0, 0.0], rate=0.5, engine=engine)
        sequential.append(ref.weights)
    assert any(np.array_equal(model.weights, W) for W in sequential)


def test_weights_and_their_default_metric_are_read_only():
    model = _model()
    for array in (model.weights, model.metric_weights):
        with pytest.raises(ValueError):
            array[..., 0] = 0.0


def test_a_mapping_used_during_adaptation_answers_with_one_set_of_weights(engine):
    model = _model()
    inverse = model.mapping([1, 2], [0], engine=engine)
    values = _queries()[:, 1:]
    rng = np.random.default_rng(1)
    states = [model.weights]
    answers = []
    stop = threading.Event()

    def map_until_stopped():
        while not stop.is_set():
            answers.append(inverse(values, full_output=True)[1].s)

    worker = threading.Thread(target=map_until_stopped)
    worker.start()
    try:
        for _ in range(25):
            q = rng.uniform(0.0, 1.5, 8)
            model.adapt(np.c_[q, np.sin(2 * q) + 0.05, q ** 2], [1.0, 0.0, 0.0], rate=0.3,
                        engine=engine)
            states.append(model.weights)
    finally:
        stop.set()
        worker.join()
    assert answers
    X = np.c_[np.full(len(values), np.nan), values]
    expected = [PSOM(W, model.nodes, domain=model.domain).complete(X, engine=engine).s
                for W in states]
    for s in answers:
        assert any(np.array_equal(s, e) for e in expected)
    np.testing.assert_array_equal(inverse(values, full_output=True)[1].s, expected[-1])
