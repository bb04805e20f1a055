"""Sect. 8.1: inverse kinematics of a TUM-like robot finger (Table 8.1, Fig. 8.3).

The finger geometry is ours (`psom.tasks.finger`): the numbers are comparable in
kind to the book's, not digit for digit.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from ..baselines import baseline_predictions, nrms
from .._manifold import PSOM
from ..tasks import finger
from . import Context, Result, experiment
from ._common import add_range, plt_or_none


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


#: Finger set-ups the book leaves open: link proportions l1:l2:l3 (it gives "the human index
#: finger scaled to about 110 %" and a 160 mm workspace) ...
LINK_PROPORTIONS = ((0.48, 0.30, 0.22), (0.55, 0.27, 0.18), (0.40, 0.33, 0.27))
#: ... the flexion range of the coupled distal joints (deg; the human PIP joint reaches ~110) ...
DISTAL_LIMITS = (90.0, 110.0)
#: ... and what "500 randomly chosen positions" are: uniform joint angles or uniform in space.
TEST_DISTRIBUTIONS = ("uniform angles", "uniform positions")
#: The book's workspace length; every variant is scaled to it.
BOOK_WORKSPACE_MM = 160.0


def _uniform_positions(links: Sequence[float], ranges: NDArray[np.float64], size: int,
                       rng: np.random.Generator) -> NDArray[np.float64]:
    """Joint angles whose tips are uniform in the workspace: uniform angles resampled with
    weights |det dr/dtheta| (the volume each angle cell maps to)."""
    theta = rng.uniform(ranges[:, 0], ranges[:, 1], (40 * size, 3))
    h = 1e-3
    J = np.stack([(finger.forward(theta + h * e, links) - finger.forward(theta - h * e, links))
                  / (2 * h) for e in np.eye(3)], axis=-1)
    volume = np.abs(np.linalg.det(J))
    return theta[rng.choice(len(theta), size, replace=False, p=volume / volume.sum())]


def _setup_errors(ctx: Context, size: int) -> dict[str, list[float]]:
    """NRMS and mean deviation (mm) of the n = 3 PSOM for every finger set-up variant."""
    out: dict[str, list[float]] = {"NRMS": [], "mean": []}
    rng = np.random.default_rng([ctx.seed, 81])
    for proportions in LINK_PROPORTIONS:
        for limit in DISTAL_LIMITS:
            ranges = finger.RANGES.copy()
            ranges[2, 1] = limit
            unit = finger.workspace_length(links=proportions, ranges=ranges)
            links = tuple(BOOK_WORKSPACE_MM / unit * np.array(proportions))
            def tip(q: NDArray[np.float64], links: Sequence[float] = links
                    ) -> NDArray[np.float64]:
                return finger.forward(q, links)

            model = PSOM.from_function(tip, ranges, [3] * 3)
            for dist in TEST_DISTRIBUTIONS:
                theta = (rng.uniform(ranges[:, 0], ranges[:, 1], (size, 3))
                         if dist == "uniform angles" else
                         _uniform_positions(links, ranges, size, rng))
                r = finger.forward(theta, links)
                pred = model.complete(np.c_[np.full((size, 3), np.nan), r]).x[:, :3]
                reached = finger.forward(pred, links)
                out["NRMS"].append(nrms(reached, r))
                out["mean"].append(float(np.mean(np.linalg.norm(reached - r, axis=1))))
    return out


_SETUP_LABEL = "PSOM n=3, finger set-ups (link proportions, distal limit, test points)"
_SETUP_NOTE = ("Set-up rows ('over finger set-ups'): the finger's dimensions are ours, so the "
               "n = 3 PSOM is rebuilt for link proportions l1:l2:l3 of "
               f"{', '.join(':'.join(f'{x:g}' for x in p) for p in LINK_PROPORTIONS)}, coupled "
               f"distal joints flexing to {' or '.join(f'{v:g}' for v in DISTAL_LIMITS)} deg, "
               "each scaled to the book's 160 mm workspace, and tested on random joint angles "
               "or on positions uniform in the workspace (uniform angles resampled by "
               "|det dr/dtheta|); pistons are left out of these models (they are neither "
               "inputs nor scored).")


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
    size = 100 if ctx.quick else 500
    add_range(res, _SETUP_LABEL, "NRMS Cartesian", _BOOK_8_1["PSOM"][0],
              _setup_errors(ctx, size)["NRMS"])
    res.notes.append(_SETUP_NOTE)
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
    add_range(res, _SETUP_LABEL, "mean Cartesian deviation", 1.6,
              _setup_errors(ctx, len(r))["mean"], "mm")
    res.notes.append(_SETUP_NOTE)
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
