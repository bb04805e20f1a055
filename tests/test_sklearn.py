import re
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("sklearn")

from sklearn.base import clone  # noqa: E402
from sklearn.exceptions import NotFittedError  # noqa: E402
from sklearn.model_selection import GridSearchCV, KFold  # noqa: E402
from sklearn.pipeline import make_pipeline  # noqa: E402
from sklearn.preprocessing import StandardScaler  # noqa: E402
from sklearn.utils.estimator_checks import parametrize_with_checks  # noqa: E402

import psom  # noqa: E402
from psom import PSOMError, ShapeError  # noqa: E402
from psom.errors import (CompletionError, ConvergenceWarning,  # noqa: E402
                         ExtrapolationWarning)
from psom.sklearn import (AUTO_MAX_NODES_PER_AXIS, MIN_SKLEARN_VERSION,  # noqa: E402
                          PSOMRegressor, PSOMRegressorCV)
import planar_arm  # noqa: E402

_MANY_FEATURES = ("the check's data have 10 features: a lattice over them has more reference "
                  "vectors than the check's samples determine (or than MAX_NODES allows); a "
                  "PSOM is a low-dimensional manifold model")
_UNDERDETERMINED = ("10-20 samples in 4-5 dimensions cannot fix the 2^k multilinear functions "
                    "that the smoothing penalty leaves free; the scattered fit refuses rather "
                    "than invent them")


def expected_failures(estimator) -> dict[str, str]:
    """Checks that cannot apply to the scattered layout (PSOMRegressor(), PSOMRegressorCV).

    Each of them passes with the self-organizing layout, the second instance below;
    the "grid" layout needs rows on a lattice of grid_shape, which generic check data
    are not, so it is tested directly in this file instead.
    """
    if estimator.get_params().get("layout") == "self-organize":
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
                          PSOMRegressor(layout="self-organize", grid_shape=(3, 3), random_state=0),
                          PSOMRegressorCV(n_nodes=(3, 4), smoothing=(1e-6, 1e-2))],
                         expected_failed_checks=expected_failures)
def test_sklearn_estimator_checks(estimator, check):
    check(estimator)


def arm(q):
    return planar_arm.arm(q, second=0.7)


RANGES = np.array([[0.2, 1.4], [0.4, 1.8]])


def grid_samples(n=3, spacing="chebyshev"):
    make = psom.nodes.chebyshev if spacing == "chebyshev" else psom.nodes.equidistant
    axes = [make(n, lo, hi) for lo, hi in RANGES]
    Q = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 2)
    return Q, arm(Q), axes


def test_grid_layout_reads_nodes_from_the_data_and_maps_both_ways():
    Q, XY, axes = grid_samples(4)
    # Chebyshev samples lie inside RANGES: the border strips of q are extrapolation
    reg = PSOMRegressor(grid_shape=(4, 4), extrapolation="ignore").fit(Q, XY)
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
    reg = PSOMRegressor(grid_shape=(6,), layout="self-organize", random_state=5)
    a = reg.fit(t[:, None], t ** 2)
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
    with pytest.raises(ShapeError, match=r"grid_shape \(12,\) over latent .* needs 12 rows"):
        PSOMRegressor(grid_shape=(12,)).fit(Q, XY)
    with pytest.raises(ShapeError, match="more than"):
        PSOMRegressor(n_nodes=3).fit(np.random.default_rng(0).normal(size=(50, 8)), np.zeros(50))
    with pytest.raises(ShapeError, match=r"50 rows cannot determine .* at least 2\^8 rows"):
        PSOMRegressor().fit(np.random.default_rng(0).normal(size=(50, 8)), np.zeros(50))
    with pytest.raises(PSOMError, match="n_nodes must be 'auto' or an int"):
        PSOMRegressor(n_nodes="many").fit(Q, XY)
    with pytest.raises(PSOMError, match="extrapolation must be"):
        PSOMRegressor(extrapolation="loud").fit(Q, XY)
    with pytest.raises(ValueError, match="layout must be"):
        PSOMRegressor(layout="magic").fit(Q, XY)
    with pytest.raises(NotFittedError):
        PSOMRegressor().predict(Q)
    reg = PSOMRegressor(grid_shape=(3, 3)).fit(Q, XY)
    with pytest.raises(ValueError, match="features"):
        reg.predict(Q[:, :1])
    with pytest.raises(ShapeError, match=r"shape \(N, 2\)"):
        reg.inverse(np.zeros((3, 3)))


def bilinear_grid(n=5, lo=1.0, hi=3.0):
    """A grid of y = x1 * x2 + 2 x1: linear along every lattice line."""
    g = np.linspace(lo, hi, n)
    X = np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1).reshape(-1, 2)
    return X, X[:, 0] * X[:, 1] + 2.0 * X[:, 0]


def test_grid_search_cv_on_grid_data_fits_every_fold():
    X, y = bilinear_grid()
    pipe = make_pipeline(StandardScaler(), PSOMRegressor(grid_shape=(5, 5)))
    search = GridSearchCV(pipe, {"psomregressor__smoothing": [1e-6, 1e-3]},
                          cv=KFold(5, shuffle=True, random_state=0), error_score="raise")
    search.fit(X, y)
    scores = np.array([search.cv_results_[f"split{i}_test_score"] for i in range(5)])
    assert np.all(np.isfinite(scores))
    # the penalty vanishes on functions linear along each axis: held-out nodes come back exactly
    assert np.all(scores > 1.0 - 1e-9)
    assert search.best_estimator_[-1].layout_ == "grid"


def test_grid_rows_missing_nodes_fall_back_to_the_smoothed_fit_on_that_lattice():
    X, y = bilinear_grid()
    full = PSOMRegressor(grid_shape=(5, 5)).fit(X, y)
    held_out = np.arange(25) % 6 == 0                      # nodes 0, 6, 12, 18, 24
    part = PSOMRegressor(grid_shape=(5, 5)).fit(X[~held_out], y[~held_out])
    assert part.model_.shape == (5, 5)
    assert all(np.array_equal(a, b) for a, b in zip(part.model_.nodes, full.model_.nodes))
    assert np.allclose(part.model_.weights, full.model_.weights, atol=1e-6)
    assert np.allclose(part.predict(X[held_out]), y[held_out], atol=1e-6)
    # a whole interior lattice line missing: the axis is filled in equidistantly
    line = X[:, 0] == 2.0
    gap = PSOMRegressor(grid_shape=(5, 5)).fit(X[~line], y[~line])
    assert np.allclose(gap.model_.nodes[0], full.model_.nodes[0])
    assert np.allclose(gap.predict(X[line]), y[line], atol=1e-6)
    with pytest.raises(ShapeError, match="samples cannot determine"):
        PSOMRegressor(grid_shape=(5, 5), smoothing=0.0).fit(X[~held_out], y[~held_out])


def test_grid_layout_without_grid_shape_reads_the_lattice_from_the_rows():
    X, y = bilinear_grid(4)
    reg = PSOMRegressor(layout="grid").fit(X[:, [0, 1]], y)
    assert reg.model_.shape == (4, 4)
    assert np.array_equal(reg.model_.weights.reshape(16, 3), np.c_[X, y])
    sub = X[:, 1] <= 2.0                          # 4 x 2 of the 4 x 4 nodes
    assert PSOMRegressor(layout="grid").fit(X[sub], y[sub]).model_.shape == (4, 2)


def test_shuffled_grid_rows_give_the_grid_model():
    X, y = bilinear_grid(4)
    order = np.random.default_rng(0).permutation(len(y))
    a = PSOMRegressor(grid_shape=(4, 4)).fit(X, y)
    b = PSOMRegressor(grid_shape=(4, 4)).fit(X[order], y[order])
    assert np.array_equal(a.model_.weights, b.model_.weights)
    assert all(np.array_equal(u, v) for u, v in zip(a.model_.nodes, b.model_.nodes))


def test_rows_on_no_lattice_of_the_shape_are_refused():
    rng = np.random.default_rng(5)
    S = rng.uniform(-1.0, 1.0, (200, 2))
    with pytest.raises(ShapeError, match=r"grid_shape \(10, 20\).*feature 0 takes 200 distinct"):
        PSOMRegressor(grid_shape=(10, 20)).fit(S, np.sin(S[:, 0]))
    X, y = bilinear_grid(5)
    with pytest.raises(ShapeError, match=r"feature 1 takes 5 distinct values \(> 4\)"):
        PSOMRegressor(grid_shape=(5, 4)).fit(X, y)
    with pytest.raises(ShapeError, match="feature 0 takes a single value"):
        PSOMRegressor(grid_shape=(2, 5)).fit(np.c_[np.ones(5), np.arange(5.0)], np.arange(5.0))


def test_predict_outside_the_training_domain_warns_raises_or_stays_quiet():
    X, y = bilinear_grid()
    inside, outside = [[1.5, 2.5], [2.2, 1.1]], [[1.5, 2.5], [9.0, 9.0]]
    reg = PSOMRegressor(grid_shape=(5, 5)).fit(X, y)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert np.allclose(reg.predict(inside), [6.75, 6.82])       # x1 * x2 + 2 x1
        assert np.allclose(reg.predict(X), y)           # the border rows are inside
    with pytest.warns(ExtrapolationWarning, match=r"1 of 2 queries \(rows 1\)"):
        reg.predict(outside)
    with pytest.warns(ExtrapolationWarning, match="outside the training domain"):
        reg.inverse([50.0], X=[[np.nan, 2.0]])           # x1 = 50 / 4: beyond x1 <= 3
    with pytest.raises(CompletionError, match="outside the training domain"):
        clone(reg).set_params(extrapolation="raise").fit(X, y).predict(outside)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        clone(reg).set_params(extrapolation="ignore").fit(X, y).predict(outside)


def test_inverse_of_an_unreachable_target_inside_the_domain_warns_as_nearest():
    x = np.linspace(1.0, 3.0, 5)[:, None]
    reg = PSOMRegressor(grid_shape=(5,)).fit(x, (x[:, 0] - 2.0) ** 2)
    with pytest.warns(ConvergenceWarning, match=r"1 of 2 queries \(rows 1\) did not match "
                                                r"\(1 NEAREST"):
        back = reg.inverse([0.25, -1.0])                   # (x - 2)^2 never reaches -1
    assert back[0, 0] == pytest.approx(1.5, abs=1e-6) or back[0, 0] == pytest.approx(2.5, abs=1e-6)
    assert back[1, 0] == pytest.approx(2.0, abs=1e-3)      # the nearest point: the minimum
    status = reg.complete(np.c_[np.full(2, np.nan), [0.25, -1.0]]).status
    assert list(status) == [psom.Status.MATCHED, psom.Status.NEAREST]


def smooth(X):
    return np.sin(2.0 * X[:, 0]) * np.cos(X[:, 1])


def test_default_node_count_follows_the_number_of_samples():
    rng = np.random.default_rng(6)
    T = rng.uniform(-0.9, 0.9, (500, 2))
    errors = {}
    for n_samples, expected in ((18, 3), (50, 5), (400, AUTO_MAX_NODES_PER_AXIS)):
        X = rng.uniform(-1.0, 1.0, (n_samples, 2))
        auto = PSOMRegressor(extrapolation="ignore").fit(X, smooth(X))   # T leaves small boxes
        assert auto.model_.shape == (expected, expected)
        errors[n_samples] = np.sqrt(np.mean((auto.predict(T) - smooth(T)) ** 2))
    three = PSOMRegressor(n_nodes=3).fit(X, smooth(X))
    assert errors[400] < 0.1 * np.sqrt(np.mean((three.predict(T) - smooth(T)) ** 2))
    assert errors[400] < errors[50] < errors[18]


def test_regressor_cv_picks_the_best_candidate_and_refits_it():
    rng = np.random.default_rng(7)
    X = rng.uniform(-1.0, 1.0, (120, 2))
    y = smooth(X) + 0.01 * rng.standard_normal(120)
    folds = KFold(4, shuffle=True, random_state=1)
    reg = PSOMRegressorCV(n_nodes=(2, 4, 6, 40), smoothing=(1e-6, 1e-2), cv=folds).fit(X, y)
    assert sorted(set(reg.cv_results_["param_n_nodes"])) == [2, 4, 6]    # 40^2 > MAX_NODES
    search = GridSearchCV(PSOMRegressor(extrapolation="ignore"),
                          {"n_nodes": [2, 4, 6], "smoothing": [1e-6, 1e-2]}, cv=folds).fit(X, y)
    assert (reg.n_nodes_, reg.smoothing_) == (search.best_params_["n_nodes"],
                                              search.best_params_["smoothing"])
    assert reg.best_score_ == pytest.approx(search.best_score_)
    assert reg.model_.shape == (reg.n_nodes_,) * 2
    T = rng.uniform(-0.9, 0.9, (300, 2))
    assert np.allclose(reg.predict(T), search.best_estimator_.predict(T))
    assert reg.inverse(reg.predict(T[:5]), X=np.c_[T[:5, 0], np.full(5, np.nan)]).shape == (5, 2)
    with pytest.raises(ShapeError, match=r"n_nodes \[40\]: no candidate"):
        PSOMRegressorCV(n_nodes=(40,)).fit(X, y)
    with pytest.raises(ShapeError, match=r"at least 2\^3 rows"):
        PSOMRegressorCV().fit(X[:7, [0, 1, 1]], y[:7])
    with pytest.raises(PSOMError, match="smoothing must be"):
        PSOMRegressorCV(smoothing=(-1.0,)).fit(X, y)


def test_inverse_from_a_fitted_pipeline():
    Q, XY, _ = grid_samples(5, "equidistant")
    pipe = make_pipeline(StandardScaler(), PSOMRegressor(grid_shape=(5, 5))).fit(Q, XY)
    q = np.array([[0.5, 1.0], [1.1, 0.7]])
    back = pipe[:-1].inverse_transform(pipe[-1].inverse(arm(q)))
    assert np.max(np.abs(back - q)) < 0.01


def test_scikit_learn_floor_matches_pyproject_and_is_checked():
    tomllib = pytest.importorskip("tomllib")
    pyproject = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())
    floor = ".".join(map(str, MIN_SKLEARN_VERSION))
    assert pyproject["project"]["optional-dependencies"]["sklearn"] == [f"scikit-learn>={floor}"]
    code = ("import sklearn; sklearn.__version__ = '1.5.2'\n"
            "try:\n    import psom.sklearn\nexcept ImportError as e:\n    print(e)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert f"scikit-learn >= {floor}" in out and "found scikit-learn 1.5.2" in out
    assert "install scikit-learn" not in out and "psom[sklearn]" not in out


def test_api_page_examples_run_and_do_what_they_say():
    page = (Path(__file__).parents[1] / "docs" / "api" / "sklearn.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", page, flags=re.S)
    assert len(blocks) == 3
    ns: dict = {}
    for code in blocks[:2]:
        exec(compile(code, "sklearn.md", "exec"), ns)
    search, x = ns["search"], ns["x"]
    assert all(np.all(np.isfinite(search.cv_results_[f"split{i}_test_score"])) for i in range(5))
    assert x[0, 1] == pytest.approx(0.5)
    assert np.sin(2.0 * x[0, 0]) * np.cos(x[0, 1]) == pytest.approx(0.4, abs=0.01)
    pytest.importorskip("pandas")   # the third: names from DataFrames
    exec(compile(blocks[2], "sklearn.md", "exec"), ns)
    assert list(ns["named"].get_feature_names_out()) == ["w", "zeta"]
    np.testing.assert_allclose(ns["w_zeta"], ns["y"].iloc[:3].to_numpy(), atol=1e-9)


def _named_frame():
    pd = pytest.importorskip("pandas")
    g = np.linspace(0.5, 1.5, 4)
    A, phi, k = (a.ravel() for a in np.meshgrid(g, g, g, indexing="ij"))
    X = pd.DataFrame({"A": A, "phi": phi, "k": k})
    y = pd.DataFrame({"w": A * k, "zeta": phi + k})
    return pd, X, y


def test_dataframe_names_flow_through_a_pipeline_into_the_model_and_out():
    pd, X, y = _named_frame()
    pipe = make_pipeline(StandardScaler(), PSOMRegressor(grid_shape=(4, 4, 4)))
    pipe.set_output(transform="pandas").fit(X, y)
    reg = pipe[-1]
    assert list(reg.feature_names_in_) == ["A", "phi", "k"]
    assert list(pipe.get_feature_names_out()) == ["w", "zeta"]
    assert reg.model_.names == ("A", "phi", "k", "w", "zeta")
    # the fitted model maps by the DataFrame's names, in the pipeline's (scaled) inputs
    forward = reg.model_.mapping(["A", "phi", "k"], ["w", "zeta"])
    scaled = pipe[:-1].transform(X.iloc[:5])
    np.testing.assert_allclose(forward(scaled.to_numpy()), y.iloc[:5].to_numpy(), atol=1e-9)
    np.testing.assert_allclose(pipe.predict(X.iloc[:5]), y.iloc[:5].to_numpy(), atol=1e-9)
    # and backwards: A and k from phi, w and zeta
    inverse = reg.model_.mapping(["phi", "w", "zeta"], ["A", "k"])
    row = np.c_[scaled.to_numpy()[:, [1]], y.iloc[:5].to_numpy()]
    np.testing.assert_allclose(inverse(row), scaled.to_numpy()[:, [0, 2]], atol=1e-6)
    # completions carry the names too
    assert reg.complete(np.c_[scaled.to_numpy(), np.full((5, 2), np.nan)]).names == \
        reg.model_.names


def test_dataframe_fit_without_pipeline_and_a_named_series():
    pd, X, y = _named_frame()
    reg = PSOMRegressor(grid_shape=(4, 4, 4)).fit(X, y["w"])
    assert reg.model_.names == ("A", "phi", "k", "w")
    assert list(reg.get_feature_names_out()) == ["w"]
    assert list(reg.get_feature_names_out(["A", "phi", "k"])) == ["w"]
    with pytest.raises(psom.NameMismatchError, match="not the feature names"):
        reg.get_feature_names_out(["A", "k", "phi"])
    np.testing.assert_allclose(reg.model_.mapping(["A", "phi", "k"], ["w"])([[1.0, 0.5, 1.5]]),
                               [[1.5]], atol=1e-9)
    # predict by DataFrame (scikit-learn checks the column names against feature_names_in_)
    np.testing.assert_allclose(reg.predict(X.iloc[:3]), y["w"].iloc[:3], atol=1e-9)


def test_unnamed_data_get_scikit_learn_style_names():
    X = np.stack(np.meshgrid(np.linspace(0, 1, 3), np.linspace(0, 1, 3), indexing="ij"),
                 -1).reshape(-1, 2)
    reg = PSOMRegressor(grid_shape=(3, 3)).fit(X, X.sum(axis=1))
    assert not hasattr(reg, "feature_names_in_")
    assert reg.model_.names == ("x0", "x1", "y")
    assert list(reg.get_feature_names_out()) == ["y"]
    two = PSOMRegressor(grid_shape=(3, 3)).fit(X, np.c_[X.sum(axis=1), X[:, 0]])
    assert two.model_.names == ("x0", "x1", "y0", "y1")
    cv = psom.sklearn.PSOMRegressorCV(n_nodes=(3,), smoothing=(1e-6,), cv=3).fit(X, X[:, 0])
    assert cv.model_.names == ("x0", "x1", "y")


def test_output_names_never_clash_with_feature_names():
    pd = pytest.importorskip("pandas")
    g = np.linspace(0, 1, 3)
    X = pd.DataFrame(np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2),
                     columns=["y", "x"])
    reg = PSOMRegressor(grid_shape=(3, 3)).fit(X, X.sum(axis=1).to_numpy())
    assert reg.model_.names == ("y", "x", "_y")
    with pytest.raises(psom.NameMismatchError, match="also names of X's features"):
        PSOMRegressor(grid_shape=(3, 3)).fit(X, pd.Series(X.sum(axis=1), name="x"))


def test_cv_model_maps_by_the_dataframe_names():
    pd = pytest.importorskip("pandas")
    rng = np.random.default_rng(0)
    X = pd.DataFrame(rng.uniform(-1, 1, (80, 2)), columns=["A", "phi"])
    y = pd.DataFrame({"w": X.A + 0.5 * X.phi, "zeta": X.A * X.phi})
    cv = psom.sklearn.PSOMRegressorCV(n_nodes=(3, 4), smoothing=(1e-6,), random_state=0)
    cv.fit(X, y)
    assert cv.model_.names == ("A", "phi", "w", "zeta")
    out = cv.model_.mapping(["A", "phi"], ["w", "zeta"])([[0.2, -0.4]])
    np.testing.assert_allclose(out, [[0.0, -0.08]], atol=1e-6)


def test_regressor_cv_auto_lets_the_kernel_manifold_compete():
    """method="auto": the kernel manifold is one more candidate in the same folds; the
    winner is the candidate with the best mean score of an independent search."""
    rng = np.random.default_rng(11)
    X = rng.uniform(-1.0, 1.0, (60, 2))
    y = np.sin(2.0 * X[:, 0]) * np.cos(1.5 * X[:, 1])
    folds = KFold(4, shuffle=True, random_state=2)
    reg = PSOMRegressorCV(n_nodes=(3, 5), smoothing=(1e-6, 1e-2), cv=folds,
                          method="auto").fit(X, y)
    kernel = GridSearchCV(PSOMRegressor(layout="kernel", extrapolation="ignore"), {"layout":
                          ["kernel"]}, cv=folds).fit(X, y).best_score_
    lattice = GridSearchCV(PSOMRegressor(layout="scattered", extrapolation="ignore"),
                           {"n_nodes": [3, 5], "smoothing": [1e-6, 1e-2]}, cv=folds).fit(X, y)
    assert reg.best_score_ == pytest.approx(max(kernel, lattice.best_score_))
    assert reg.layout_ == ("kernel" if kernel > lattice.best_score_ else "scattered")
    assert reg.layout_ == "kernel"  # on these smooth scattered samples the kernel wins
    assert isinstance(reg.model_, psom.KernelPSOM)
    assert (reg.n_nodes_, reg.smoothing_) == (None, None)
    assert reg.model_.metadata["fit"]["method"] == "kernel"
    T = rng.uniform(-0.9, 0.9, (200, 2))
    assert np.sqrt(np.mean((reg.predict(T) - np.sin(2 * T[:, 0]) * np.cos(1.5 * T[:, 1])) ** 2)) \
        < np.sqrt(np.mean((lattice.best_estimator_.predict(T)
                           - np.sin(2 * T[:, 0]) * np.cos(1.5 * T[:, 1])) ** 2))
    lattice_only = PSOMRegressorCV(n_nodes=(3, 5), smoothing=(1e-6, 1e-2), cv=folds).fit(X, y)
    assert lattice_only.layout_ == "scattered"
    assert lattice_only.best_score_ == pytest.approx(lattice.best_score_)
    with pytest.raises(psom.errors.OptionError, match="method"):
        PSOMRegressorCV(method="best").fit(X, y)
