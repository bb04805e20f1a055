"""Chapter 5 illustrations: small PSOMs in 3-D and 4-D, topological defects, extrapolation.

Fig. 5.1-5.4, 5.7, 5.8 on the task maps of `psom.tasks.toymaps` (our coordinates:
the book draws these maps without listing them). The quantities are the ones the
figures illustrate: how well the manifold follows the target map, that a 2x2 lattice
is a "soap film" (zero pure second derivatives), that swapped nodes are still
reproduced but the inverse direction gets several best matches, and how the
polynomial manifold bends beyond the training range.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from .._manifold import PSOM
from ..tasks import toymaps
from . import Context, Result, experiment
from ._common import add_baselines, plt_or_none


def _model(W: NDArray[np.float64]) -> PSOM:
    n = W.shape[0]
    return PSOM(W, [np.linspace(0.0, 1.0, n)] * (W.ndim - 1))


def _rms(pred: NDArray[np.float64], truth: NDArray[np.float64]) -> float:
    return float(np.sqrt(np.mean(np.sum((pred - truth) ** 2, axis=-1))))


def _multiple_solutions(model: PSOM, targets: np.ndarray) -> float:
    """Fraction of X_34 targets with more than one exact best match s* (from 4x4 starts)."""
    starts = toymaps.s_grid(4)
    B, K = len(targets), len(starts)
    X = np.full((B * K, model.d), np.nan)
    X[:, 2:] = np.repeat(targets, K, axis=0)
    comp = model.complete(X, s0=np.tile(starts, (B, 1)), margin=0.5)
    s = comp.s.reshape(B, K, model.m)
    lower, upper = model.node_box.T
    box = np.all((comp.s > lower - 1e-6) & (comp.s < upper + 1e-6), axis=1)
    exact = (comp.cost < 1e-12).reshape(B, K) & box.reshape(B, K)
    gap = np.linalg.norm(s[:, :, None] - s[:, None, :], axis=-1)
    pair = exact[:, :, None] & exact[:, None, :] & (gap > 1e-3)
    return float(np.mean(np.any(pair, axis=(1, 2))))


def _grid_figure(ctx: Context, res: Result, name: str, models: Sequence[PSOM],
                 titles: Sequence[str], k: int = 15, scales: Sequence[float] = (1.0,)) -> None:
    plt = plt_or_none(ctx)
    if plt is None:
        return
    from ..plot import lattice

    fig, axes = plt.subplots(1, len(models), figsize=(4 * len(models), 4), squeeze=False)
    for ax, model, title in zip(axes[0], models, titles):
        for scale, color in zip(scales, "br"):
            lattice(model, [2, 3], ax, lines=k, extend=(scale - 1.0) / 2.0, nodes=None,
                    color=color, lw=0.6)
        lattice(model, [2, 3], ax, lines=0, nodes="lattice", node_style={"ms": 6})
        ax.set_title(title)
        ax.set_aspect("equal")
    ctx.savefig(fig, name, res)


def _annulus_fit(ctx: Context, name: str, n: int, note: str) -> Result:
    """Fig. 5.1 / 5.2: an n x n PSOM of the quarter annulus against the target and baselines."""
    res = Result()
    model = _model(toymaps.grid_4d(n))
    k = 8 if ctx.quick else 15
    S = toymaps.s_grid(k)
    truth = toymaps.annulus(S)
    res.add(f"{n}x{n} PSOM, {k}x{k} test grid", "RMS |dX34|", None, _rms(model(S)[:, 2:], truth))
    W = model.weights.reshape(-1, 4)
    add_baselines(res, ctx, f"{n}x{n} samples", "RMS |dX34|", lambda p: _rms(p, truth), W[:, :2],
                  W[:, 2:], S, grid=model.nodes)
    res.notes.append(note)
    _grid_figure(ctx, res, name, [model], [f"{n}x{n} PSOM, X34 projection"])
    return res


@experiment("fig-5.1", section="5.1", title="3x3 PSOM in a 4-D embedding space", plots=True)
def fig_5_1(ctx: Context) -> Result:
    return _annulus_fit(ctx, "fig-5.1", 3,
                        "Target X34 = quarter annulus (1 + s2)(cos, sin)(pi s1 / 2), X12 = s "
                        "(ours). Baselines get the same nine (X12, X34) samples; RGI is linear "
                        "(3 nodes).")


@experiment("fig-5.2", section="5.1", title="2x2 PSOM in a 4-D embedding space", plots=True)
def fig_5_2(ctx: Context) -> Result:
    return _annulus_fit(ctx, "fig-5.2", 2,
                        "Same corners as fig-5.1: with two nodes per axis the bending is lost, "
                        "the error is the annulus' curvature; the RBF baseline needs >= 4 "
                        "samples.")


def _soap_film_rows(res: Result, W: np.ndarray, label: str, k: int) -> PSOM:
    model = _model(W)
    a = np.linspace(0.0, 1.0, k)
    S = np.stack(np.meshgrid(*[a] * model.m, indexing="ij"), -1).reshape(-1, model.m)
    H = model.hessian(S)
    pure = np.abs(np.diagonal(H, axis1=-2, axis2=-1)).max()
    mixed = np.abs(H - np.einsum("...ii->...i", H)[..., None] * np.eye(model.m)).max()
    res.add(f"{label}: pure d2w/ds_i^2", "max |.|", None, pure)
    res.add(f"{label}: mixed d2w/ds_i ds_j", "max |.|", None, mixed)
    nodes = model.node_points().reshape(-1, model.m)
    res.add(f"{label}: reference vectors reproduced", "max |w(a) - w_a|", None,
            np.abs(model(nodes) - W.reshape(-1, W.shape[-1])).max())
    return model


@experiment("fig-5.3", section="5.1", title="2x2 PSOM in 3-D: the soap film", plots=True)
def fig_5_3(ctx: Context) -> Result:
    res = Result()
    model = _soap_film_rows(res, toymaps.corners_3d(), "2x2 in 3-D", 11)
    res.notes.append("A 2x2 lattice gives a bilinear manifold: zero pure second derivatives (the "
                     "'source free' membrane), curvature only in the mixed term.")
    plt = plt_or_none(ctx)
    if plt is not None:
        from ..plot import lattice

        fig = plt.figure(figsize=(4, 4))
        ax = fig.add_subplot(111, projection="3d")
        lattice(model, [0, 1, 2], ax, lines=11, lw=0.6, node_style={"ms": 6})
        ctx.savefig(fig, "fig-5.3", res)
    return res


@experiment("fig-5.4", section="5.1", title="2x2x2 PSOM: a twisted cube", plots=True)
def fig_5_4(ctx: Context) -> Result:
    res = Result()
    model = _soap_film_rows(res, toymaps.cube_corners_3d(0.5), "2x2x2, top twisted 0.5 rad", 6)
    res.notes.append("Eight corners of a cube whose top face is turned by 0.5 rad (ours): "
                     "trilinear, so again only mixed second derivatives.")
    plt = plt_or_none(ctx)
    if plt is not None:
        from ..plot import lattice

        fig = plt.figure(figsize=(4, 4))
        ax = fig.add_subplot(111, projection="3d")
        lattice(model, [0, 1, 2], ax, lines=(6, 6, 3), along=(0, 1), nodes=None, lw=0.6)
        ctx.savefig(fig, "fig-5.4", res)
    return res


@experiment("fig-5.7", section="5.4", title="Topological defects by swapping two nodes", plots=True)
def fig_5_7(ctx: Context) -> Result:
    res = Result()
    k = 6 if ctx.quick else 12
    S = toymaps.s_grid(k)
    truth = toymaps.annulus(S)
    models = []
    for n, (a, b) in ((2, ((0, 0), (1, 0))), (3, ((2, 1), (2, 2)))):
        good = _model(toymaps.grid_4d(n))
        bad = _model(toymaps.swap_nodes(good.weights, a, b))
        models.append(bad)
        nodes = bad.node_points().reshape(-1, 2)
        res.add(f"{n}x{n} swapped {a}<->{b}", "max |w(a) - w_a|", None,
                np.abs(bad(nodes) - bad.weights.reshape(-1, 4)).max())
        res.add(f"{n}x{n} swapped", "RMS |dX34| vs target", None, _rms(bad(S)[:, 2:], truth))
        res.add(f"{n}x{n} correct", "RMS |dX34| vs target", None, _rms(good(S)[:, 2:], truth))
        for kind, model in (("swapped", bad), ("correct", good)):
            res.add(f"{n}x{n} {kind}, inverse X34 -> s", "fraction with > 1 best match", None,
                    _multiple_solutions(model, model(S)[:, 2:]))
    res.notes.append("Inverse completions are started from a 4x4 grid of points in S; a target "
                     "counts as ambiguous when two exact (cost < 1e-12) solutions inside the "
                     "node box differ by more than 1e-3 in s.")
    _grid_figure(ctx, res, "fig-5.7", models, ["2x2 swapped", "3x3 swapped"])
    return res


@experiment("fig-5.8", section="5.5", title="Extrapolation to 190 % of the training range",
            plots=True)
def fig_5_8(ctx: Context) -> Result:
    res = Result()
    model = _model(toymaps.grid_4d(3))
    k = 15 if ctx.quick else 29
    S = toymaps.s_grid(k, 1.9)
    inside = np.all((S >= 0.0) & (S <= 1.0), axis=1)
    dev = np.linalg.norm(model(S)[:, 2:] - toymaps.annulus(S), axis=1)
    res.add("inside the training range", "RMS |dX34|", None, np.sqrt(np.mean(dev[inside] ** 2)))
    res.add("extrapolated ring (100-190 %)", "RMS |dX34|", None,
            np.sqrt(np.mean(dev[~inside] ** 2)))
    # The target's Jacobian determinant is -pi (1 + s2) / 2 < 0 everywhere: a PSOM determinant
    # of the other sign marks the in-folding that gives several best matches in X34.
    flipped = np.linalg.det(model.jacobian(S, components=[2, 3])) > 0
    res.add("inside", "fraction with folded orientation", None, np.mean(flipped[inside]))
    res.add("extrapolated ring", "fraction with folded orientation", None,
            np.mean(flipped[~inside]))
    res.notes.append("Folded orientation: det(dX34/ds) has the opposite sign of the target's, "
                     "i.e. the manifold has folded over (Sect. 5.5: multiple solutions).")
    _grid_figure(ctx, res, "fig-5.8", [model], ["3x3 PSOM, 100 % and 190 % grids"], 15, (1.9, 1.0))
    return res
