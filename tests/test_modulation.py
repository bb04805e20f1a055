import numpy as np
import pytest

from psom import PSOM
from psom.errors import MetricError, NameMismatchError, PSOMError
from psom._local import LocalPSOM
from psom.modulation import WeightSchedule, augment, complete_modulated, discomfort


def _plane():
    # y = a + b: one input leaves a one-dimensional solution line (a redundancy)
    f = lambda q: (q[:, 0] + q[:, 1])[:, None]  # noqa: E731
    model = PSOM.from_function(f, [(0.0, 1.0), (0.0, 1.0)], [3, 3], names=["a", "b", "y"])
    return augment(model, {"c": lambda w: discomfort(w[:, 1], 0.0, 1.0)})


def test_auxiliary_component_with_zero_weight_changes_nothing():
    aug = _plane()
    plain = PSOM(aug.weights[..., :3], aug.nodes, names=["a", "b", "y"])
    X = np.array([[np.nan, np.nan, 0.7], [np.nan, np.nan, 1.6]])
    r_aug = aug.complete(np.c_[X, np.full(2, np.nan)])
    r = plain.complete(X)
    np.testing.assert_array_equal(r_aug.s, r.s)
    np.testing.assert_array_equal(r_aug.x[:, :3], r.x)


def test_modulation_reaches_secondary_goal_and_meets_primary_exactly():
    aug = _plane()
    X = np.array([[np.nan, np.nan, 1.2, 0.0], [np.nan, np.nan, 0.9, 0.0]])
    s0 = np.array([[0.2, 1.0], [0.9, 0.0]])
    out, path = complete_modulated(aug, X, auxiliary={"c": 0.05}, s0=s0, return_path=True)
    np.testing.assert_allclose(aug(out.s, ["y"])[:, 0], X[:, 2], atol=1e-9)
    assert np.all(np.abs(out.s[:, 1] - 0.5) < 0.05)  # b pulled to mid range
    assert discomfort(out.s[:, 1], 0, 1).max() < discomfort(s0[:, 1], 0, 1).min()
    assert path.shape == (9, 2, 2)
    np.testing.assert_array_equal(path[0], s0)
    # without modulation the start is kept (already a solution up to the interpolation)
    lazy = aug.complete(np.c_[X[:, :3], np.full(2, np.nan)], s0=s0)
    assert np.abs(lazy.s[:, 1] - s0[:, 1]).max() < 0.2


def test_augment_keeps_the_local_psom_configuration():
    model = LocalPSOM.from_function(np.sin, [(0.0, 3.0)], [7], subgrid=3, names=["q", "y"])
    aug = augment(model, {"c": lambda w: w[:, 0] ** 2})
    assert isinstance(aug, LocalPSOM) and aug.subgrid == (3,) and aug.d == 3


def test_schedule_and_bad_input():
    assert WeightSchedule.geometric(3, 0.1).factors == (1.0, 0.1, 0.0)
    with pytest.raises(PSOMError, match="end at exactly 0"):
        WeightSchedule([1.0, 0.5])
    with pytest.raises(PSOMError, match=">= 0"):
        WeightSchedule([1.0, -0.5, 0.0])
    aug = _plane()
    with pytest.raises(NameMismatchError, match="clash"):
        augment(aug, {"y": lambda w: w[:, 0]})
    with pytest.raises(MetricError, match="both a primary and an auxiliary"):
        complete_modulated(aug, [np.nan, np.nan, 1.0, 0.0], [0, 0, 1.0, 1.0],
                           auxiliary={"c": 0.1})
    with pytest.raises(MetricError, match="target value"):
        complete_modulated(aug, [np.nan, np.nan, 1.0, np.nan], auxiliary={"c": 0.1})
