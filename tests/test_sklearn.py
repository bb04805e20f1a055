import numpy as np
import pytest

pytest.importorskip("sklearn")

from sklearn.base import clone  # noqa: E402
from sklearn.exceptions import NotFittedError  # noqa: E402
from sklearn.utils.estimator_checks import parametrize_with_checks  # noqa: E402

import psom  # noqa: E402
from psom import ShapeError  # noqa: E402
from psom.sklearn import MAX_NODES, PSOMRegressor  # noqa: E402

_MANY_FEATURES = (f"the check's data have 10 features: a {3}^10 lattice exceeds MAX_NODES = "
                  f"{MAX_NODES}; a PSOM is a low-dimensional manifold model")
_UNDERDETERMINED = ("10-20 random or integer-valued samples in 4-5 dimensions determine fewer "
                    "reference vectors than the 3^k lattice has; the scattered fit refuses "
                    "rather than invent them")


def expected_failures(estimator) -> dict[str, str]:
    """Checks that cannot apply to the default (scattered, 3 nodes per feature) layout.

    Each of them passes with the self-organizing layout, the second instance below;
    the "grid" layout needs prod(grid_shape) rows in lattice order, which generic
    check data never are, so it is tested directly in this file instead.
    """
    if estimator.get_params()["layout"] == "self-organize":
        return {}
    return {
        "check_dtype_object": _MANY_FEATURES,
        "check_regressors_train": _MANY_FEATURES,
        "check_regressor_data_not_an_array": _MANY_FEATURES,
        "check_regressor_multioutput": _MANY_FEATURES,
        "check_regressors_int": _MANY_FEATURES,
        "check_n_features_in_after_fitting": _UNDERDETERMINED,
        "check_estimators_dtypes": _UNDERDETERMINED,
        "check_regressors_no_decision_function": _UNDERDETERMINED,
    }


@parametrize_with_checks([PSOMRegressor(),
                          PSOMRegressor(layout="self-organize", grid_shape=(3, 3), random_state=0)],
                         expected_failed_checks=expected_failures)
def test_sklearn_estimator_checks(estimator, check):
    check(estimator)


def arm(q):
    a, b = q[:, 0], q[:, 0] + q[:, 1]
    return np.c_[np.cos(a) + 0.7 * np.cos(b), np.sin(a) + 0.7 * np.sin(b)]


RANGES = np.array([[0.2, 1.4], [0.4, 1.8]])


def grid_samples(n=3, spacing="chebyshev"):
    make = psom.nodes.chebyshev if spacing == "chebyshev" else psom.nodes.equidistant
    axes = [make(n, lo, hi) for lo, hi in RANGES]
    Q = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 2)
    return Q, arm(Q), axes


def test_grid_layout_reads_nodes_from_the_data_and_maps_both_ways():
    Q, XY, axes = grid_samples(4)
    reg = PSOMRegressor(grid_shape=(4, 4)).fit(Q, XY)
    assert reg.layout_ == "grid" and reg.n_features_in_ == 2 and reg.n_outputs_ == 2
    assert all(np.array_equal(a, b) for a, b in zip(reg.model_.nodes, axes))
    rng = np.random.default_rng(1)
    q = rng.uniform(RANGES[:, 0], RANGES[:, 1], (200, 2))
    assert np.max(np.abs(reg.predict(q) - arm(q))) < 0.02       # forward kinematics
    back = reg.inverse(arm(q))                                    # inverse kinematics
    assert np.max(np.abs(arm(back) - arm(q))) < 0.02
    # any split of known components: q1 and the x coordinate given, q2 and y completed
    # (x = cos q1 + 0.7 cos(q1 + q2) pins q2 down while q1 + q2 stays clear of pi)
    ok = q.sum(axis=1) < 2.6
    mixed = reg.complete(np.c_[q[:, :1], np.full(200, np.nan), arm(q)[:, :1],
                               np.full(200, np.nan)][ok])
    assert mixed.all_converged and np.max(np.abs(mixed.x[:, 1] - q[ok, 1])) < 0.05
    assert reg.score(q, arm(q)) > 0.999


def test_grid_rows_are_the_reference_vectors_in_c_order():
    Q, XY, _ = grid_samples(3, "equidistant")
    reg = PSOMRegressor(grid_shape=(3, 3)).fit(Q, XY[:, 0])
    assert np.array_equal(reg.model_.weights.reshape(9, 3), np.c_[Q, XY[:, 0]])
    assert reg.predict(Q[:2]).shape == (2,)
    assert np.allclose(reg.predict(Q), XY[:, 0], atol=1e-9)


def test_grid_with_latent_parameters_uses_equidistant_nodes():
    t = np.linspace(0.0, 1.0, 5)
    X, y = np.c_[np.cos(t), np.sin(t)], t ** 2        # 2 features on a 1-D lattice
    reg = PSOMRegressor(grid_shape=(5,)).fit(X, y)
    assert np.array_equal(reg.model_.nodes[0], np.linspace(-1, 1, 5))
    assert abs(reg.predict(np.c_[np.cos(0.3), np.sin(0.3)])[0] - 0.09) < 1e-3


def test_scattered_layout_fits_jittered_samples():
    rng = np.random.default_rng(2)
    q = rng.uniform(RANGES[:, 0], RANGES[:, 1], (120, 2))
    reg = PSOMRegressor(grid_shape=(5, 5), layout="scattered", smoothing=0.0).fit(q, arm(q))
    t = rng.uniform(RANGES[:, 0] + 0.1, RANGES[:, 1] - 0.1, (100, 2))
    assert np.max(np.abs(reg.predict(t) - arm(t))) < 2e-3


def test_self_organize_orders_unordered_rows_deterministically():
    rng = np.random.default_rng(3)
    t = rng.uniform(0.0, 1.0, 300)
    a = PSOMRegressor(grid_shape=(6,), layout="self-organize", random_state=5).fit(t[:, None], t ** 2)
    b = clone(a).fit(t[:, None], t ** 2)
    assert np.array_equal(a.model_.weights, b.model_.weights)
    assert np.max(np.abs(a.predict([[0.2], [0.5], [0.8]]) - [0.04, 0.25, 0.64])) < 0.03


def test_partial_fit_learns_outputs_from_scratch():
    rng = np.random.default_rng(4)
    reg = PSOMRegressor(grid_shape=(4, 4), learning_rate=0.8)
    target = lambda s: s[:, 0] * s[:, 1] + s[:, 0] ** 2  # noqa: E731
    test = rng.uniform(-0.9, 0.9, (200, 2))
    errors = []
    for _ in range(4):
        s = rng.uniform(-1.0, 1.0, (100, 2))
        reg.partial_fit(s, target(s))
        errors.append(np.mean(np.abs(reg.predict(test) - target(test))))
    # a constant rate keeps chasing the latest examples, so the error settles, not vanishes
    assert errors[-1] < 0.75 * errors[0] and errors[-1] < 0.05
    with pytest.raises(ShapeError, match="outputs"):
        reg.partial_fit(s, np.c_[target(s), target(s)])


def test_fitted_model_persists(tmp_path):
    Q, XY, _ = grid_samples(3)
    reg = PSOMRegressor(grid_shape=(3, 3)).fit(Q, XY)
    back = psom.load(reg.model_.save(tmp_path / "arm.npz"))
    assert np.array_equal(back.weights, reg.model_.weights)


def test_bad_input_is_reported_clearly():
    Q, XY, _ = grid_samples(3)
    with pytest.raises(ValueError, match="inconsistent numbers of samples"):
        PSOMRegressor(grid_shape=(3, 3)).fit(Q, XY[:-1])
    with pytest.raises(ShapeError, match=r"grid_shape \(3, 4\) needs 12 rows"):
        PSOMRegressor(grid_shape=(3, 4)).fit(Q, XY)
    with pytest.raises(ShapeError, match="more than"):
        PSOMRegressor().fit(np.random.default_rng(0).normal(size=(50, 8)), np.zeros(50))
    with pytest.raises(ValueError, match="layout must be"):
        PSOMRegressor(layout="magic").fit(Q, XY)
    with pytest.raises(NotFittedError):
        PSOMRegressor().predict(Q)
    reg = PSOMRegressor(grid_shape=(3, 3)).fit(Q, XY)
    with pytest.raises(ValueError, match="features"):
        reg.predict(Q[:, :1])
    with pytest.raises(ShapeError, match=r"shape \(N, 2\)"):
        reg.inverse(np.zeros((3, 3)))
