"""Component names carry through to every Completion a named model returns, whatever
path answered (single or batch, restarts, mappings, Local-PSOM, Dask, robotics)."""

import numpy as np
import pytest

import psom
from psom import PSOM, LocalPSOM
from psom.modulation import augment, complete_modulated

NAMES = ("q1", "q2", "x", "y")


def _queries(model, n=6):
    q = np.random.default_rng(1).uniform(model.domain[:, 0], model.domain[:, 1], (n, 2))
    return np.c_[np.full((n, 2), np.nan), model(q)[:, 2:]]


def test_every_completion_path_carries_the_names(arm_model):
    X = _queries(arm_model)
    results = {
        "batch": arm_model.complete(X),
        "single": arm_model.complete(X[0]),
        "restarts": arm_model.complete(X, restarts=2),
        "s0": arm_model.complete(X, s0=[0.7, 1.1]),
        "workers": arm_model.complete(np.repeat(X, 400, axis=0), workers=2, chunk_size=512),
        "indexed": arm_model.complete(X)[1:3],
        "concatenated": psom.Completion.concatenate([arm_model.complete(X[:2]),
                                                     arm_model.complete(X[2:])]),
        "mapping": arm_model.mapping(["x", "y"], ["q1", "q2"])(
            X[:, 2:], full_output=True)[1],
        "mapping single": arm_model.mapping(["x", "y"], ["q1", "q2"])(
            X[0, 2:], full_output=True)[1],
        "solutions": arm_model.solutions(X[0]),
        "local": LocalPSOM(arm_model.weights, arm_model.nodes, subgrid=3,
                           names=NAMES).complete(X),
    }
    for path, result in results.items():
        assert result.names == NAMES, path
    assert PSOM(arm_model.weights).complete(X).names is None   # a model without names


def test_modulated_and_dask_completions_carry_the_names(arm_model):
    X = _queries(arm_model)
    aug = augment(arm_model, {"c": lambda w: (w[:, 1] - 1.0) ** 2})
    goal = {"x": X[0, 2], "y": X[0, 3], "c": 0.0}
    assert complete_modulated(aug, goal, auxiliary={"c": 0.1}).names == aug.names
    da = pytest.importorskip("dask.array")
    import psom.dask

    assert psom.dask.complete(arm_model, da.from_array(X, chunks=(3, 4))).names == NAMES


@pytest.mark.parametrize("compiled", [True, False])
def test_robotics_ik_completion_carries_the_names(monkeypatch, compiled):
    rtb = pytest.importorskip("roboticstoolbox")
    from psom import robotics

    if not compiled:
        monkeypatch.setattr(robotics, "_compiled_module", lambda: None)
    robot = rtb.models.DH.UR5()
    ranges = np.radians([[-45, 45], [-135, -45], [45, 135], [-135, -45], [-135, -45],
                         [-45, 45]])
    model = robotics.from_robot(robot, 3, ranges=ranges)
    q = np.mean(ranges, axis=1)
    T = robot.fkine(q).A
    assert robotics.ik(model, robot, T).completion.names == model.names
    assert robotics.ik(model, robot, np.stack([T, T])).completion.names == model.names
