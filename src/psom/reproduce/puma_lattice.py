"""Fig. 8.5: the 27 training vectors of the 3-DOF Puma in Cartesian space, joint space and
on the node lattice (Sect. 8.1), for border-inclusive ("bounded") and Chebyshev samples.

What the figure shows in pictures is measured here: the positions alone hide the lattice
order (a sample's nearest Cartesian neighbour is often not a lattice neighbour), while the
lattice lines reveal the bent "banana" that the PSOM draws its curvature from.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import ConvexHull

from .._manifold import PSOM
from ..tasks import puma
from . import Context, Result, experiment
from ._common import plt_or_none, rng

#: The two sample sets of Sect. 8.2 (the book's Fig. 8.5 shows the bounded one).
SPACINGS = {"bounded": "equidistant", "Chebyshev": "chebyshev"}


def _lattice_neighbours(shape: tuple[int, ...]) -> NDArray[np.bool_]:
    """(N, N) bool: True where two flat node indices differ by one step along one axis."""
    index = np.stack(np.unravel_index(np.arange(int(np.prod(shape))), shape), axis=1)
    return np.abs(index[:, None, :] - index[None, :, :]).sum(axis=2) == 1


def _turning_angle(W: NDArray[np.float64], axis: int) -> float:
    """Mean angle in degrees between consecutive lattice edges along ``axis`` (0 = straight)."""
    edges = np.diff(np.moveaxis(W, axis, 0), axis=0)
    a, b = edges[:-1], edges[1:]
    cos = np.sum(a * b, -1) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))).mean())


@experiment("fig-8.5", section="8.1", title="Puma 3-DOF: the 27 training vectors in Cartesian "
            "space, joint space and on the lattice", plots=True)
def fig_8_5(ctx: Context) -> Result:
    res = Result()
    problem = puma.puma_problem(3)
    n_work = 2000 if ctx.quick else 20000
    workspace = problem.features(problem.sample_angles(n_work, rng(ctx, 85)))
    work_volume = ConvexHull(workspace).volume
    res.add("workspace (joint ranges, random angles)", "convex hull volume", None,
            work_volume / 1e6, "dm^3")
    models = {}
    for name, spacing in SPACINGS.items():
        model = models[name] = problem.build(3, spacing)
        W = model.weights
        r = W[..., 3:].reshape(-1, 3)
        q = W[..., :3].reshape(-1, 3)
        label = f"{name} 3x3x3"
        span = np.ptp(q, axis=0) / np.diff(problem.ranges, axis=1)[:, 0]
        res.add(label, "sampled share of each joint range (mean over q1..q3)", None, span.mean())
        res.add(label, "convex hull volume of the 27 positions", None,
                ConvexHull(r).volume / 1e6, "dm^3")
        dist = np.linalg.norm(r[:, None] - r[None, :], axis=-1)
        np.fill_diagonal(dist, np.inf)
        nearest = np.argmin(dist, axis=1)
        neighbours = _lattice_neighbours(model.shape)
        res.add(label, "samples whose nearest Cartesian neighbour is no lattice neighbour",
                None, np.mean(~neighbours[np.arange(len(r)), nearest]), "fraction")
        for v, joint in enumerate(problem.angle_names):
            res.add(label, f"mean lattice edge along {joint}", None,
                    np.linalg.norm(np.diff(W[..., 3:], axis=v), axis=-1).mean(), "mm")
            res.add(label, f"turning angle of the lattice lines along {joint}", None,
                    _turning_angle(W[..., 3:], v), "deg")
    res.notes += [
        "Puma 560 with the FGL parameters (as table-8.3), joints 1-3 in the book's ranges, "
        "wrist at mid range, l_z = 0; 3x3x3 samples border-inclusive ('bounded', the set of "
        "Fig. 8.4/8.5) and at the Chebyshev zeros of each range (Sect. 8.2).",
        "Turning angle: the mean angle between consecutive lattice edges along one joint axis "
        "in Cartesian space (0 for straight lattice lines): the bend of the 'banana'.",
        f"Workspace volume: convex hull of {n_work} positions from uniform random angles.",
    ]
    plt = plt_or_none(ctx)
    if plt is not None:
        _figure_8_5(ctx, res, plt, problem, models)
    return res


def _figure_8_5(ctx: Context, res: Result, plt: Any, problem: puma.PumaProblem,
                models: dict[str, PSOM]) -> None:
    from ..plot import lattice

    index = np.stack(np.meshgrid(*[np.arange(3.0)] * 3, indexing="ij"), axis=-1)
    nodes = PSOM(index, [np.arange(3.0)] * 3, names=["a1", "a2", "a3"])
    fig = plt.figure(figsize=(13, 4.2 * len(models)))
    for row, (name, model) in enumerate(models.items()):
        panels = ((list(problem.feature_names), model, f"{name}: positions r [mm]"),
                  (list(problem.angle_names), model, f"{name}: joint angles [rad]"),
                  (["a1", "a2", "a3"], nodes, "node locations a in A"))
        for col, (cols, shown, title) in enumerate(panels):
            ax = fig.add_subplot(len(models), 3, 3 * row + col + 1, projection="3d")
            lattice(shown, cols, ax=ax, nodes="lattice", color="C0", lw=0.4)
            ax.set_title(title, fontsize="small")
    ctx.savefig(fig, "fig-8.5", res)
