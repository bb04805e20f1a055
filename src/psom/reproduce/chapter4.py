"""Chapter 4 examples: the tilted plane (Fig. 4.5, 4.6) and the sphere octant (Fig. 4.7)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._manifold import PSOM
from .._search import Completion
from ..tasks import surfaces
from . import Context, Result, experiment
from ._common import add_baselines, plt_or_none


def _plane() -> PSOM:
    return PSOM(surfaces.tilted_plane(), [surfaces.NODES] * 2, names=["x1", "x2", "x3"])


def _grid(k: int) -> NDArray[np.float64]:
    """The k x k grid of [0, 1]^2 as (k*k, 2) points, first coordinate slowest."""
    a = np.linspace(0.0, 1.0, k)
    return np.stack(np.meshgrid(a, a, indexing="ij"), -1).reshape(-1, 2)


def _plane_figure(ctx: Context, res: Result, name: str, model: PSOM, X: NDArray[np.float64],
                  comp: Completion, free: int) -> None:
    plt = plt_or_none(ctx)
    if plt is None:
        return
    W = model.weights.reshape(-1, 3)
    fig = plt.figure(figsize=(12, 3))
    ax = fig.add_subplot(141, projection="3d")
    ax.scatter(*X.T, s=4)
    ax.scatter(*W.T, c="k")
    ax.set_title("(a) input grid")
    ax = fig.add_subplot(142)
    ax.plot(*comp.s.T, ".", ms=3)
    ax.set_title("(b) best match s*")
    ax = fig.add_subplot(143, projection="3d")
    ax.scatter(*comp.x.T, s=4)
    ax.scatter(*W.T, c="k")
    ax.set_title("(c) completion")
    ax = fig.add_subplot(144)
    out = [k for k in range(3) if k != free]
    ax.plot(comp.x[:, out[0]], comp.x[:, out[1]], ".", ms=3)
    ax.set_title(f"(d) x{out[0] + 1}-x{out[1] + 1} projection")
    ctx.savefig(fig, name, res)


def _plane_completion(ctx: Context, name: str, given: tuple[int, int], free: int) -> Result:
    res = Result()
    model = _plane()
    G = _grid(10)
    X = np.full((len(G), 3), np.nan)
    X[:, given] = G
    comp = model.complete(X)
    truth = (surfaces.plane_x2 if free == 1 else surfaces.plane_x3)(X[:, 0], X[:, 3 - free])
    err = np.abs(comp.x[:, free] - truth)
    res.add(f"10x10 grid, I = {{{given[0] + 1},{given[1] + 1}}}", f"max |dx{free + 1}|", None,
            err.max())
    # The lattice coordinates of a point on the plane are (x1, x3) (see tilted_plane).
    x3 = X[:, 2] if free == 1 else truth
    res.add("best match s* vs rectangular grid", "max |ds*|", None,
            np.abs(comp.s - np.stack([X[:, 0], x3], 1)).max())
    res.add("converged", "fraction", None, np.mean(comp.converged))
    res.notes.append("Nine reference vectors on the plane x2 + x3 = 1 (ours; the book shows a "
                     "tilted plane without coordinates). Quadratic Lagrange bases through "
                     "equidistant collinear points are linear, so the PSOM represents the plane "
                     "exactly: the remaining errors are the search's stopping tolerance "
                     "(xtol = 1e-4 on the step; the last step is quadratically smaller).")
    _plane_figure(ctx, res, name, model, np.nan_to_num(X), comp, free)
    return res


@experiment("fig-4.5", section="4.2", title="Tilted plane: completion of (x1, x3) -> x2",
            plots=True)
def fig_4_5(ctx: Context) -> Result:
    return _plane_completion(ctx, "fig-4.5", (0, 2), 1)


@experiment("fig-4.6", section="4.2", title="Tilted plane: completion of (x1, x2) -> x3",
            plots=True)
def fig_4_6(ctx: Context) -> Result:
    return _plane_completion(ctx, "fig-4.6", (0, 1), 2)


@experiment("fig-4.7", section="4.2", title="3x3 PSOM of the unit-sphere octant", plots=True)
def fig_4_7(ctx: Context) -> Result:
    res = Result()
    W = surfaces.sphere_octant()
    model = PSOM(W, [surfaces.NODES] * 2, names=["x1", "x2", "x3"])
    k = 7 if ctx.quick else 15
    S = _grid(k)
    radius = np.linalg.norm(model(S), axis=1)
    res.add(f"{k}x{k} grid in S", "max ||w(s)| - 1|", None, np.abs(radius - 1).max())
    # Test points on the sphere patch the mesh covers (azimuth 0..90, polar 30..90 degrees).
    rng = np.random.default_rng(ctx.seed)
    n = 100 if ctx.quick else 400
    az = rng.uniform(surfaces.SPHERE_AZIMUTH[0], surfaces.SPHERE_AZIMUTH[-1], n)
    po = rng.uniform(surfaces.SPHERE_POLAR[0], surfaces.SPHERE_POLAR[-1], n)
    T = np.stack([np.sin(po) * np.cos(az), np.sin(po) * np.sin(az), np.cos(po)], -1)
    flat = W.reshape(-1, 3)
    for free, given, pname in ((2, [0, 1], "P = diag(1,1,0)"), (0, [1, 2], "P = diag(0,1,1)")):
        Q = T.copy()
        Q[:, free] = np.nan
        comp = model.complete(Q)

        def rms(p: ArrayLike, target: NDArray[np.float64] = T[:, free]) -> float:
            return float(np.sqrt(np.mean((np.ravel(p) - target) ** 2)))

        label = f"x{free + 1}(x{given[0] + 1}, x{given[1] + 1})"
        res.add(f"{label} PSOM, {pname}", f"RMS dx{free + 1}", None, rms(comp.x[:, free]))
        nearest = np.argmin(((T[:, None, given] - flat[None, :, given]) ** 2).sum(-1), axis=1)
        res.add(f"{label} 3x3 SOM (nearest node)", f"RMS dx{free + 1}", None,
                rms(flat[nearest, free]))
        add_baselines(res, ctx, label, f"RMS dx{free + 1}", rms, flat[:, given], flat[:, free],
                      T[:, given], methods=("RBF", "GP", "MLP"))
    res.notes.append("Mesh nodes at azimuth 0/45/90 and polar angle 30/60/90 degrees (ours); test "
                     "points uniform in those angles. The SOM row is the discrete 3x3 map, the "
                     "baselines are trained on the same nine points (RGI does not apply: the "
                     "inputs are not on a grid).")
    plt = plt_or_none(ctx)
    if plt is not None:
        from ..plot import lattice

        fig = plt.figure(figsize=(9, 3))
        ax = fig.add_subplot(131, projection="3d")
        lattice(model, [0, 1, 2], ax, lines=0, nodes="lattice")
        ax.set_title("(a) 3x3 reference vectors")
        ax = fig.add_subplot(132, projection="3d")
        lattice(model, [0, 1, 2], ax, lines=k, nodes=None, lw=0.5)
        ax.set_title("(b) manifold M")
        ax = fig.add_subplot(133)
        im = ax.imshow((radius - 1).reshape(k, k).T, origin="lower", extent=(0, 1, 0, 1))
        fig.colorbar(im, ax=ax)
        ax.set_xlabel("s1")
        ax.set_ylabel("s2")
        ax.set_title("(c) |w(s)| - 1")
        ctx.savefig(fig, "fig-4.7", res)
    return res
