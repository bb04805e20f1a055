"""LocalLinearMap baseline (Eq. 3.12, soft-max option)."""

import numpy as np
import pytest

from psom import LocalLinearMap, NonFiniteError, PSOMError, ShapeError


def _bell(X):
    return np.exp(-4.0 * np.sum(X ** 2, axis=1, keepdims=True))


def test_llm_error_drops_with_more_units():
    rng = np.random.default_rng(0)
    X, T = rng.uniform(-1, 1, (2500, 2)), rng.uniform(-1, 1, (1000, 2))
    nrms = []
    for shape in [(3,), (5, 3), (13, 5)]:
        llm = LocalLinearMap(shape, random_state=0).fit(X, _bell(X))
        nrms.append(np.sqrt(np.mean((llm.predict(T) - _bell(T)) ** 2)) / np.std(_bell(T)))
    assert nrms[0] > nrms[1] > nrms[2]
    assert nrms[2] < 0.2


def test_llm_is_exact_on_a_linear_map_and_softmax_is_continuous():
    rng = np.random.default_rng(1)
    X = rng.uniform(-1, 1, (300, 2))
    A = np.array([[1.0, 2.0], [-0.5, 0.3], [0.0, 1.0]])
    Y = X @ A.T + [1.0, 0.0, -2.0]
    for softmax, blend in ((None, "lattice"), (1.0, "lattice"), (0.3, "input")):
        llm = LocalLinearMap((4, 4), softmax=softmax, blend=blend, random_state=0).fit(X, Y)
        T = rng.uniform(-1, 1, (50, 2))
        np.testing.assert_allclose(llm.predict(T), T @ A.T + [1.0, 0.0, -2.0], atol=1e-6)
    # Winner-takes-all jumps at cell borders; the input-space soft-max blend is continuous.
    x = np.linspace(-1, 1, 4000)[:, None]
    y = np.sin(3 * x)
    jumps = {}
    for softmax in (None, 0.1):
        llm = LocalLinearMap((6,), softmax=softmax, blend="input", random_state=0).fit(x, y)
        jumps[softmax] = np.max(np.abs(np.diff(llm.predict(x)[:, 0])))
    assert jumps[None] > 0.01
    assert jumps[0.1] < 3.0 * np.max(np.abs(np.diff(y[:, 0])))


def test_llm_bad_input():
    with pytest.raises(PSOMError):
        LocalLinearMap((3,)).predict([[0.0]])
    with pytest.raises(PSOMError):
        LocalLinearMap((3,), softmax=-1.0)
    with pytest.raises(ValueError):
        LocalLinearMap((3,), blend="gas")
    llm = LocalLinearMap((3,), random_state=0)
    with pytest.raises(ShapeError):
        llm.fit(np.zeros((10, 1)), np.zeros((9, 1)))
    with pytest.raises(NonFiniteError):
        llm.fit(np.full((10, 1), np.nan), np.zeros((10, 1)))
    llm.fit(np.linspace(0, 1, 10)[:, None], np.zeros((10, 1)))
    with pytest.raises(ShapeError):
        llm.predict(np.zeros((3, 2)))
