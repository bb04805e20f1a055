"""The kernel manifold's inverse search: the tensor form of a Gaussian over a lattice of
centres (psom::KernelEvaluator::lattice) and the gain-ratio damping of its search
(psom::CompletionOptions::gain_ratio), against the plain sum and the lattice's factor rule,
with the statuses checked against the true map."""

from __future__ import annotations

import numpy as np
import pytest

from psom import KernelPSOM, SearchOptions, Status
from psom import _core
from psom._kernel import FAMILIES, _KernelCompletion


def _evaluator(model: KernelPSOM, cols, tensor: bool):
    cols = np.asarray(cols, dtype=np.intp)
    c = model.choice
    return _core.kernel_evaluator(
        FAMILIES[c.family], np.ascontiguousarray(model.centres),
        np.ascontiguousarray(c.scales, dtype=float), np.ascontiguousarray(model._C[:, cols]),
        np.ascontiguousarray(model._B[:, cols]), np.ascontiguousarray(model._offset),
        np.ascontiguousarray(model._half), np.ascontiguousarray(model._axis_of[cols]), tensor)


def _evaluate(ev, S: np.ndarray, k: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    W, J = np.empty((S.shape[0], k)), np.empty((S.shape[0], k, m))
    _core.kernel_evaluate(ev, np.ascontiguousarray(S), W, J)
    return W, J


def _smooth3(s: np.ndarray) -> np.ndarray:
    return np.column_stack([np.sin(2 * s[:, 0]) + s[:, 1] * s[:, 2],
                            np.exp(-s[:, 1]) * np.cos(s[:, 2]) + 0.5 * s[:, 0] ** 2])


def _lattice_samples(shape, rng) -> np.ndarray:
    axes = [np.cumsum(0.2 + rng.uniform(0, 1, n)) for n in shape]
    S = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, len(shape))
    return S[rng.permutation(S.shape[0])]  # the lattice in no particular order


@pytest.mark.parametrize("degree", [0, 1])
def test_a_gaussian_over_a_lattice_is_evaluated_in_tensor_form_as_the_sum(degree) -> None:
    """Centres on a full (uneven, shuffled) lattice with per-axis length scales: the tensor
    form gives the summed expansion's values and Jacobian to rounding, in and far beyond
    the box, and its Jacobian matches finite differences."""
    rng = np.random.default_rng(4)
    S = _lattice_samples((4, 3, 5), rng)
    X = np.column_stack([S, _smooth3(S)])  # parameter components 0-2, expanded 3-4
    model = KernelPSOM(S, X, family="gaussian", scales=[0.9, 1.6, 1.2], degree=degree)
    cols = [3, 1, 4]  # a parameter component among the expanded ones
    tensor, summed = _evaluator(model, cols, True), _evaluator(model, cols, False)
    assert tensor.lattice and not summed.lattice
    lo, hi = S.min(0), S.max(0)
    P = rng.uniform(lo - 0.5 * (hi - lo), hi + 0.5 * (hi - lo), size=(400, 3))
    P[:20] = S[:20]  # on centres
    Wt, Jt = _evaluate(tensor, P, 3, 3)
    Ws, Js = _evaluate(summed, P, 3, 3)
    # rounding: relative to the sum of |c_i phi_i| (the expansion's cancellation)
    growth = np.abs(model._C[:, cols]).sum(0) + np.abs(model._B[:, cols]).sum(0)
    assert np.all(np.abs(Wt - Ws).max(0) <= 1e-13 * growth)
    inv_l = 1.0 / np.asarray(model.choice.scales).min()
    assert np.all(np.abs(Jt - Js).max((0, 2)) <= 1e-13 * growth * inv_l)
    np.testing.assert_array_equal(Wt[:, 1], P[:, 1])  # the parameter component, exactly
    # values-only evaluations give the same bits as those with the Jacobian
    W0 = np.empty((P.shape[0], 3))
    _core.kernel_evaluate(tensor, np.ascontiguousarray(P), W0, np.empty((0, 3, 3)))
    np.testing.assert_array_equal(W0, Wt)
    h = 1e-6
    for u in range(3):
        e = np.zeros(3)
        e[u] = h
        fd = (_evaluate(tensor, P[:50] + e, 3, 3)[0] - _evaluate(tensor, P[:50] - e, 3, 3)[0])
        np.testing.assert_allclose(Jt[:50, :, u], fd / (2 * h), atol=1e-6 * growth.max())


def test_the_tensor_form_applies_to_full_lattices_of_a_gaussian_only() -> None:
    rng = np.random.default_rng(5)
    S = _lattice_samples((3, 3, 3), rng)
    X = np.column_stack([S, _smooth3(S)])
    assert _evaluator(KernelPSOM(S, X, family="gaussian", scales=1.0), [3, 4], True).lattice
    # a lattice with a centre missing, scattered centres, a family that does not factor
    for S2, X2, family in ((S[1:], X[1:], "gaussian"),
                           (rng.uniform(0, 1, (27, 3)), None, "gaussian"),
                           (S, X, "matern52")):
        X2 = np.column_stack([S2, _smooth3(S2)]) if X2 is None else X2
        model = KernelPSOM(S2, X2, family=family, scales=1.0)
        assert not _evaluator(model, [3, 4], True).lattice


def _ill_conditioned(s: np.ndarray) -> np.ndarray:
    """A smooth 4-input map whose Jacobian is near rank-deficient over the box (three
    outputs symmetric in the inputs, nearly functions of sum s and sum s^2 alone), so an
    inverse search crawls along a curved valley."""
    return np.column_stack([np.sin(s).sum(1), np.cos(s).prod(1), (s ** 2).sum(1),
                            s[:, 0] * s[:, 1] + s[:, 2] - s[:, 3]])


@pytest.fixture(scope="module")
def hard() -> tuple[KernelPSOM, np.ndarray, np.ndarray]:
    model = KernelPSOM.from_function(_ill_conditioned, [(0.0, 1.0)] * 4, [4] * 4,
                                     family="gaussian", scales=0.5)
    rng = np.random.default_rng(11)
    q = rng.uniform(0.1, 0.9, size=(300, 4))
    return model, q, _ill_conditioned(q)


def test_gain_ratio_damping_needs_fewer_steps_and_its_statuses_stay_true(hard) -> None:
    """The kernel search's gain-ratio update against the lattice's factor rule on the same
    model and queries: fewer steps, fewer searches left unconverged, and every MATCHED
    answer of either rule matches the model (its residual within residual_tol) and, the
    model being accurate, the true map."""
    model, q, Y = hard
    inputs = (4, 5, 6, 7)
    P = np.ascontiguousarray(np.broadcast_to(model.metric_weights[list(inputs)], Y.shape))
    spans = np.ptp(model.flat_weights[:, list(inputs)], axis=0)
    found = {}
    for gain_ratio in (False, True):
        comp = _KernelCompletion(model, inputs, SearchOptions(), gain_ratio=gain_ratio)
        r = comp.completion(comp.run(np.ascontiguousarray(Y), P), False)
        matched = r.status == Status.MATCHED
        assert np.all(r.residual[matched] <= SearchOptions().residual_tol)
        true = np.abs(_ill_conditioned(r.s[matched]) - Y[matched]) / spans
        assert true.max() < 0.05
        found[gain_ratio] = r
    assert found[True].iterations.mean() < 0.8 * found[False].iterations.mean()
    assert np.sum(found[True].status == Status.NOT_CONVERGED) <= \
        np.sum(found[False].status == Status.NOT_CONVERGED)
    # the public search is the gain-ratio one
    mine = model.mapping([4, 5, 6, 7], [0, 1, 2, 3])(Y, full_output=True)[1]
    np.testing.assert_array_equal(mine.iterations, found[True].iterations)


def test_a_target_the_model_cannot_reach_is_never_matched(hard) -> None:
    """Targets beyond the map's image (one output pushed past its range over the box) end
    NEAREST or EXTRAPOLATED, never MATCHED, however the damping moves."""
    model, q, Y = hard
    far = Y[:60].copy()
    span = np.ptp(model.flat_weights[:, 4:], axis=0)
    far[:, 1] = model.flat_weights[:, 5].max() + 0.5 * span[1]
    r = model.complete(np.column_stack([np.full((60, 4), np.nan), far]))
    assert not np.any(r.status == Status.MATCHED)
    assert np.all(r.residual[r.status == Status.NEAREST] > SearchOptions().residual_tol)
