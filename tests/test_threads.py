"""A model shared between threads: completions see one set of weights, no update is lost."""

import itertools
import threading

import numpy as np
import pytest

from psom import PSOM


def _model():
    return PSOM.from_function(lambda q: np.c_[np.sin(2 * q), q ** 2], [(0.0, 1.5)], [6])


def _queries(n=40):
    q = np.linspace(0.05, 1.45, n)
    return np.c_[np.full(n, np.nan), np.sin(2 * q), q ** 2]


def _adapt_while_answering(model, answer):
    """Adapt the model 25 times while another thread keeps calling ``answer()``.

    Returns the weight sets the model went through and the answers given meanwhile.
    """
    rng = np.random.default_rng(0)
    states = [model.weights]
    answers = []
    stop = threading.Event()

    def answer_until_stopped():
        while not stop.is_set():
            answers.append(answer())

    worker = threading.Thread(target=answer_until_stopped)
    worker.start()
    try:
        for _ in range(25):
            q = rng.uniform(0.0, 1.5, 8)
            model.adapt(np.c_[q, np.sin(2 * q) + 0.05, q ** 2], [1.0, 0.0, 0.0], rate=0.3)
            states.append(model.weights)
    finally:
        stop.set()
        worker.join()
    assert answers
    return states, answers


def _answers_of(model, states, X, **options):
    """s* of the queries X on a fresh model with each of the weight sets."""
    return [PSOM(W, model.nodes, domain=model.domain).complete(X, **options).s
            for W in states]


def test_completions_during_adaptation_each_see_one_set_of_weights():
    model = _model()
    X = _queries()
    states, results = _adapt_while_answering(model,
                                             lambda: model.complete(X).s)
    # every answer given while the weights changed is the answer of one of the weight sets
    answers = _answers_of(model, states, X)
    for s in results:
        assert any(np.array_equal(s, a) for a in answers)
    # and the idle model answers as a fresh model with its final weights
    np.testing.assert_array_equal(model.complete(X).s, answers[-1])


def test_concurrent_adaptations_lose_no_update():
    base = _model()
    examples = [np.array([[q, np.sin(2 * q) + 0.1, q ** 2]]) for q in (0.3, 0.8, 1.2)]
    model = PSOM(base.weights, base.nodes, domain=base.domain)
    barrier = threading.Barrier(len(examples))

    def adapt(x):
        barrier.wait()
        model.adapt(x, [1.0, 0.0, 0.0], rate=0.5)

    threads = [threading.Thread(target=adapt, args=(x,)) for x in examples]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    sequential = []
    for order in itertools.permutations(examples):
        ref = PSOM(base.weights, base.nodes, domain=base.domain)
        for x in order:
            ref.adapt(x, [1.0, 0.0, 0.0], rate=0.5)
        sequential.append(ref.weights)
    assert any(np.array_equal(model.weights, W) for W in sequential)


def test_weights_and_their_default_metric_are_read_only():
    model = _model()
    for array in (model.weights, model.metric_weights):
        with pytest.raises(ValueError):
            array[..., 0] = 0.0


def test_a_mapping_used_during_adaptation_answers_with_one_set_of_weights():
    model = _model()
    inverse = model.mapping([1, 2], [0])
    values = _queries()[:, 1:]
    states, answers = _adapt_while_answering(
        model, lambda: inverse(values, full_output=True)[1].s)
    # a prepared mapping does not retry NEAREST queries (SearchOptions.retries)
    expected = _answers_of(model, states, np.c_[np.full(len(values), np.nan), values],
                           retries=0)
    for s in answers:
        assert any(np.array_equal(s, e) for e in expected)
    np.testing.assert_array_equal(inverse(values, full_output=True)[1].s, expected[-1])
