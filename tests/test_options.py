"""Keyword options: unknown names are refused by every function that takes ``**options``
(naming the closest valid one), and ``metric=`` is the metric's name everywhere, with
``weights=`` kept working behind a DeprecationWarning."""

import warnings

import numpy as np
import pytest

import psom
from psom import PSOM, LocalPSOM, MetaPSOM, OptionError
from psom.modulation import augment, complete_modulated
from psom.multistart import solutions
from psom._tbox import PSOMTBox

NAN = np.nan


@pytest.fixture
def model():
    return PSOM.from_function(lambda q: np.c_[np.sin(q[:, 0]), q[:, 0] ** 2], [(0.0, 1.5)], [5],
                              names=["q", "y", "z"])


def _meta():
    tboxes = [PSOMTBox(PSOM([[0.0, 0.0 + c], [1.0, 1.0 + c]]), [1]) for c in (0.0, 1.0, 2.0)]
    return MetaPSOM.invest([[0.0], [1.0], [2.0]], tboxes, shape=(3,))


def _calls(model):
    """(label, call with a misspelt option, the name it should suggest)."""
    x = [NAN, 0.5, NAN]
    meta = _meta()
    tbox = PSOMTBox(PSOM([[0.0, 0.0], [1.0, 1.0]]), [1])
    aug = augment(PSOM.from_function(lambda q: q[:, :1] + q[:, 1:], [(0, 1), (0, 1)], [3, 3],
                                     names=["a", "b", "y"]), {"c": lambda w: w[:, 1] ** 2})
    return [
        ("PSOM.complete", lambda o: model.complete(x, **o), {"max_iters": 3}, "max_iter"),
        ("PSOM.complete", lambda o: model.complete(x, **o), {"metrc": [0, 1, 0]}, "metric"),
        ("PSOM.complete", lambda o: model.complete(x, **o), {"restart": 2}, "restarts"),
        ("LocalPSOM.complete", lambda o: LocalPSOM(model.weights, subgrid=3).complete(x, **o),
         {"x_tol": 1e-3}, "xtol"),
        ("PSOM.solutions", lambda o: model.solutions(x, **o), {"start": 8}, "starts"),
        ("solutions", lambda o: solutions(model, x, **o), {"merge_tl": 1e-3}, "merge_tol"),
        ("PSOM.mapping", lambda o: model.mapping(["y"], ["q"], **o), {"stric": True}, "strict"),
        ("Mapping", lambda o: psom.Mapping(model, ["y"], ["q"], **o), {"margn": 0.1}, "margin"),
        ("PSOM.adapt", lambda o: model.adapt([0.1, 0.1, 0.0], **o, rate=0.1), {"progres": True},
         "progress"),
        ("psom.adapt", lambda o: psom.adapt(model, [0.1, 0.1, 0.0], **o, rate=0.1),
         {"lambda_0": 0.1}, "lambda0"),
        ("MetaPSOM.predict", lambda o: meta.predict([0.5], **o), {"max_itr": 3}, "max_iter"),
        ("MetaPSOM.adapt", lambda o: meta.adapt(tbox, [0.5], **o), {"hesian": "full"},
         "hessian"),
        ("PSOMTBox.fine_tune", lambda o: tbox.fine_tune([0.5, 0.5], rate=0.1, **o),
         {"workerz": 1}, "workers"),
        ("complete_modulated", lambda o: complete_modulated(aug, {"y": 1.2, "c": 0.0},
                                                            auxiliary={"c": 0.1}, **o),
         {"stage_iters": 2}, "stage_iter"),
        ("LocalLinearMap", lambda o: psom.LocalLinearMap((3,), **o), {"step": 10}, "steps"),
    ]


def test_unknown_options_name_the_closest_valid_one(model):
    for label, call, option, meant in _calls(model):
        (wrong,) = option
        with pytest.raises(OptionError) as info:
            call(option)
        message = str(info.value)
        assert f"unknown option {wrong!r}" in message, label
        assert f"did you mean {meant!r}" in message, (label, message)
        # and the valid name is accepted where the misspelt one was not
        assert meant in message.split("valid options: ")[1].split(", ")


def test_an_option_close_to_nothing_gets_the_list_only(model):
    with pytest.raises(OptionError, match="unknown option 'colour'; valid options: "
                                          "border_shift, bounds, "):
        model.complete([NAN, 0.5, NAN], colour="red")


def test_dask_complete_refuses_unknown_options_before_any_work(model):
    pytest.importorskip("dask")
    import psom.dask

    with pytest.raises(OptionError, match="did you mean 'restarts'"):
        psom.dask.complete(model, np.array([[NAN, 0.5, NAN]]), restrts=2)


def _pairs(model):
    """(label, call with metric=, the same call with weights=): metric on y only."""
    x = np.array([[NAN, 0.5, NAN], [NAN, 0.8, NAN]])
    p = [0.0, 1.0, 0.0]
    train = np.array([[0.2, np.sin(0.2), 0.04], [0.9, np.sin(0.9), 0.81]])
    meta = _meta()
    return [
        ("PSOM.complete", lambda **k: model.complete(x, **k).x),
        ("PSOM.solutions", lambda **k: model.solutions(x[0], **k).x),
        ("multistart.solutions", lambda **k: solutions(model, x[0], **k).x),
        ("PSOM.adapt", lambda **k: model.snapshot().adapt(train, rate=0.5, **k).s),
        ("psom.adapt", lambda **k: psom.adapt(model.snapshot(), train, rate=0.5, **k).s),
        ("MetaPSOM.predict", lambda **k: meta.predict([[0.5], [1.5]], **k)[0]),
    ], p


def test_metric_is_the_name_everywhere_and_weights_warns(model):
    calls, p = _pairs(model)
    for label, call in calls:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # metric= warns about nothing
            new = call(metric=p if label != "MetaPSOM.predict" else [1.0])
        with pytest.warns(DeprecationWarning, match="use metric=") as record:
            old = call(weights=p if label != "MetaPSOM.predict" else [1.0])
        # the warning points at the caller's line, this file, not at psom's internals
        assert record[0].filename == __file__, (label, record[0].filename)
        np.testing.assert_array_equal(new, old, err_msg=label)
        with pytest.raises(psom.MetricError, match="metric= only"):
            call(metric=p, weights=p)


def test_fine_tune_and_meta_adapt_take_metric():
    meta = _meta()
    for name in ("metric", "weights"):
        tbox = PSOMTBox(PSOM([[0.0, 0.0], [1.0, 1.0]]), [1])
        with warnings.catch_warnings():
            warnings.simplefilter("error" if name == "metric" else "ignore")
            meta.adapt(tbox, [0.5], **{name: [1.0]})
            tbox.fine_tune([[0.5, 2.0]], rate=0.5, **{name: [1.0, 0.0]})
        if name == "metric":
            by_metric = tbox.omega
    np.testing.assert_array_equal(tbox.omega, by_metric)
    with pytest.warns(DeprecationWarning, match="use metric="):
        meta.adapt(PSOMTBox(PSOM([[0.0, 0.0], [1.0, 1.0]]), [1]), [0.5], weights=[1.0])
    with pytest.warns(DeprecationWarning, match="use metric="):
        PSOMTBox(PSOM([[0.0, 0.0], [1.0, 1.0]]), [1]).fine_tune([[0.5, 2.0]], rate=0.5,
                                                                 weights=[1.0, 0.0])
