"""One test per bad input of the core: typed errors (ValueError subclasses) with clear messages."""

import numpy as np
import pytest

from psom import (PSOM, MetricError, NameMismatchError, NodeSetError, NonFiniteError, OptionError,
                  PSOMError, ShapeError)


@pytest.fixture
def model():
    rng = np.random.default_rng(0)
    return PSOM(rng.normal(size=(3, 3, 4)), names=["a", "b", "c", "d"])


def test_all_errors_are_value_errors():
    for cls in (ShapeError, NonFiniteError, NodeSetError, MetricError, NameMismatchError):
        assert issubclass(cls, PSOMError) and issubclass(cls, ValueError)


def test_weights_of_wrong_rank():
    with pytest.raises(ShapeError, match=r"\(n_1, ..., n_m, d\)"):
        PSOM(np.zeros(5))


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_weights_with_nan_or_inf(bad):
    W = np.zeros((2, 2, 3))
    W[1, 0, 2] = bad
    with pytest.raises(NonFiniteError, match="NaN or infinity"):
        PSOM(W)


def test_axis_with_fewer_than_two_nodes():
    with pytest.raises(NodeSetError, match="n >= 2, got 1"):
        PSOM(np.zeros((1, 3)))


@pytest.mark.parametrize("axis", [[0.0, 0.0, 1.0], [0.0, 2.0, 1.0]])
def test_repeated_or_non_increasing_nodes(axis):
    with pytest.raises(NodeSetError, match="strictly increasing"):
        PSOM(np.zeros((3, 2)), [axis])


def test_x_of_wrong_length(model):
    with pytest.raises(ShapeError, match=r"shape \(4,\) or \(B, 4\)"):
        model.complete([1.0, 2.0])


def test_x_with_infinity(model):
    with pytest.raises(NonFiniteError, match="infinity"):
        model.complete([np.inf, np.nan, np.nan, np.nan])


def test_query_with_no_known_component(model):
    with pytest.raises(MetricError, match="no known component"):
        model.complete(np.array([[0.1, 0.2, np.nan, np.nan], [np.nan] * 4]))


@pytest.mark.parametrize("weights", [[-1.0, 1, 0, 0], [np.nan, 1, 0, 0], [np.inf, 1, 0, 0]])
def test_negative_or_non_finite_metric_weights(model, weights):
    with pytest.raises(MetricError, match="finite and >= 0"):
        model.complete([0.1, 0.2, 0.3, 0.4], metric=weights)


def test_positive_weight_on_unknown_component(model):
    with pytest.raises(MetricError, match="component 3 has weight"):
        model.complete([0.1, 0.2, np.nan, np.nan], metric=[1, 1, 0, 1])


def test_metric_weights_of_wrong_shape(model):
    with pytest.raises(ShapeError, match="metric must have shape"):
        model.complete([0.1, 0.2, np.nan, np.nan], metric=[1, 1])


def test_names_of_wrong_count():
    with pytest.raises(NameMismatchError, match="got 2 names for 4 components"):
        PSOM(np.zeros((2, 4)), names=["a", "b"])


def test_duplicated_names():
    with pytest.raises(NameMismatchError, match="repeated: \\['a'\\]"):
        PSOM(np.zeros((2, 3)), names=["a", "b", "a"])


def test_unknown_names_in_a_mapping_or_query(model):
    with pytest.raises(NameMismatchError, match="unknown component name 'zz'"):
        model.mapping(["a", "zz"], ["c"])
    with pytest.raises(NameMismatchError, match="unknown component names \\['q'\\]"):
        model.complete({"q": 1.0})


def test_dict_query_on_unnamed_model():
    with pytest.raises(NameMismatchError, match="no component names"):
        PSOM(np.zeros((2, 2))).complete({"a": 1.0})


def test_mapping_inputs_checked(model):
    f = model.mapping(["a", "b"], ["c"])
    with pytest.raises(ShapeError, match=r"\(B, 2\)"):
        f([[1.0, 2.0, 3.0]])
    with pytest.raises(NonFiniteError):
        f([[np.nan, 1.0]])


def test_bad_start_points_and_options(model):
    with pytest.raises(ShapeError, match="s0 must have shape"):
        model.complete([0.1, 0.2, np.nan, np.nan], s0=[0.0, 0.0, 0.0])
    with pytest.raises(NonFiniteError, match="s0"):
        model.complete([0.1, 0.2, np.nan, np.nan], s0=[np.nan, 0.0])
    with pytest.raises(ValueError, match="hessian"):
        model.complete([0.1, 0.2, np.nan, np.nan], hessian="bfgs")
    with pytest.raises(ValueError, match="max_iter"):
        model.complete([0.1, 0.2, np.nan, np.nan], max_iter=0)
    with pytest.raises(OptionError, match="unknown option 'tolerance'"):
        model.complete([0.1, 0.2, np.nan, np.nan], tolerance=1e-3)


def test_parameter_points_checked(model):
    with pytest.raises(ShapeError, match=r"\(\.\.\., 2\)"):
        model(np.zeros((4, 3)))
    with pytest.raises(NonFiniteError):
        model.jacobian([np.nan, 0.0])


def test_from_function_checks_its_inputs():
    with pytest.raises(ShapeError, match="ranges must have shape"):
        PSOM.from_function(lambda q: q, [(0, 1)], (3, 3))
    with pytest.raises(ShapeError, match="one row per point"):
        PSOM.from_function(lambda q: q[:2], [(0, 1)], (3,))
    with pytest.raises(ValueError, match="spacing"):
        PSOM.from_function(lambda q: q, [(0, 1)], (3,), spacing="random")
