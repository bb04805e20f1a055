"""Sect. 8.1: inverse kinematics of a TUM-like robot finger (Table 8.1, Fig. 8.3).

The finger geometry is ours (`psom.tasks.finger`): the numbers are comparable in
kind to the book's, not digit for digit.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..baselines import baseline_predictions, nrms
from ..manifold import PSOM
from ..tasks import finger
from . import Context, Result, experiment
from ._common import plt_or_none


def _model(n: int) -> PSOM:
    return PSOM.from_function(lambda q: np.c_[finger.pistons(q), finger.forward(q)],
                              finger.RANGES, [n] * 3, names=finger.NAMES)


def _test_targets(seed: int, size: int) -> NDArray[np.float64]:
    """Tip positions (size, 3) of joint angles drawn uniformly in the finger's ranges."""
    rng = np.random.default_rng(seed)
    return finger.forward(rng.uniform(finger.RANGES[:, 0], finger.RANGES[:, 1], (size, 3)))


def _psom_inverse(model: PSOM, r: np.ndarray) -> NDArray[np.float64]:
    X = np.full((len(r), 9), np.nan)
    X[:, 6:] = r
    return model.complete(X).x[:, :3]


def _cartesian(theta_pred: np.ndarray, r: np.ndarray) -> tuple[float, float]:
    """(NRMS, mean deviation in mm) of the positions reached by the predicted joint angles."""
    reached = finger.forward(theta_pred)
    return nrms(reached, r), float(np.mean(np.linalg.norm(reached - r, axis=1)))


_BOOK_8_1 = {"MLP 3-50-3": (0.72, 0.57, 0.54), "MLP 3-100-3": (0.86, 0.64, 0.51),
             "PSOM": (0.062, 0.037, 0.004)}


@experiment("table-8.1", section="8.1", title="TUM-like finger: inverse kinematics r -> theta")
def table_8_1(ctx: Context) -> Result:
    res = Result()
    r = _test_targets(ctx.seed, 100 if ctx.quick else 500)
    sizes = (3,) if ctx.quick else (3, 4, 5)
    for j, n in enumerate(sizes):
        model = _model(n)
        e, _ = _cartesian(_psom_inverse(model, r), r)
        res.add(f"PSOM n={n}", "NRMS Cartesian", _BOOK_8_1["PSOM"][j], e)
        W = model.weights.reshape(-1, 9)
        for hidden in () if ctx.quick else (50, 100):
            pred = baseline_predictions(W[:, 6:], W[:, :3], r, seed=ctx.seed, methods=["MLP"],
                                        mlp_hidden=(hidden,))["MLP"]
            name = f"MLP 3-{hidden}-3"
            res.add(f"{name} n={n}", "NRMS Cartesian", _BOOK_8_1[name][j], _cartesian(pred, r)[0])
        others = ["RBF"] if ctx.quick else ["RBF", "GP"]
        for name, pred in baseline_predictions(W[:, 6:], W[:, :3], r, seed=ctx.seed,
                                               methods=others).items():
            res.add(f"{name} n={n}", "NRMS Cartesian", None, _cartesian(pred, r)[0])
    res.notes.append(f"Our finger geometry (workspace length {finger.workspace_length():.0f} mm, "
                     "book 160 mm); test set of random joint angles, uniform. NRMS = RMS of the "
                     "Cartesian deviation of the reached position over the RMS spread of the "
                     "targets.")
    res.notes.append("The MLPs (tanh hidden layer, linear outputs) are trained with L-BFGS on "
                     "standardised inverted pairs (r -> theta), not with the book's 100,000 "
                     "steepest-descent steps, so they are much better than the book's. RGI does "
                     "not apply (the inputs r are not on a grid). At the banana tip several "
                     "training samples share one position r with different theta3, so the exact "
                     "interpolants (RBF, and the GP, whose maximum-likelihood length scales "
                     "collapse to their lower bound) are ill-posed: the PSOM's lattice resolves "
                     "this, a one-way regressor cannot.")
    return res


@experiment("fig-8.3", section="8.1", title="TUM-like finger: inverse kinematics error vs nodes",
            plots=True)
def fig_8_3(ctx: Context) -> Result:
    res = Result()
    r = _test_targets(ctx.seed, 100 if ctx.quick else 500)
    sizes = (3, 4) if ctx.quick else tuple(range(3, 9))
    errors = []
    for n in sizes:
        _, mean = _cartesian(_psom_inverse(_model(n), r), r)
        errors.append(mean)
        res.add(f"PSOM n={n}", "mean Cartesian deviation", 1.6 if n == 3 else None, mean, "mm")
    res.notes.append("Book value: 1.6 mm for n = 3 from the text of Sect. 8.1; the other points "
                     "of Fig. 8.3 are not given as numbers.")
    plt = plt_or_none(ctx)
    if plt is not None:
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.5))
        for ax, scale in zip(axes, ("linear", "log")):
            ax.plot(sizes, errors, "*-")
            ax.set_yscale(scale)
            ax.set_xlabel("nodes per axis n")
            ax.set_ylabel("mean Cartesian error [mm]")
        ctx.savefig(fig, "fig-8.3", res)
    return res
