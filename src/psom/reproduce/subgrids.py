"""The Local-PSOM figures: Fig. 6.2 (the procedure), 6.3 (sub-grid sizes), 6.4 (sub-grid
selection rules) and 6.7 (equidistant, Chebyshev and local PSOMs on one 5x5 set).

The RMS rows of Fig. 6.6 (`fig-6.6`) cover the bell for every n; these experiments add
what the surface plots show: the largest jump of a mapping (discontinuity), its symmetry,
and the overshoot at the margins. The book gives these figures as pictures without
numbers, so every book value is None.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._local import LocalPSOM
from .._manifold import PSOM
from .._search import Completion, ranked_nodes
from ..tasks import bell, surfaces
from . import Context, Result, experiment
from ._common import plt_or_none, rng
from .local_psom import bell_models

#: Test points of the RMS rows: the generator of fig-6.6, so the RMS values agree with it.
BELL_SALT = 66
#: Sub-grid of the L-PSOM procedure of Fig. 6.2 (3 of 7 per axis).
PLANE_NODES, PLANE_SUBGRID = 7, 3


def _bell_grid(k: int) -> tuple[np.ndarray, np.ndarray]:
    """A k x k grid of the square (flat (k*k, 2), first axis slowest) and its axis."""
    a = np.linspace(*bell.RANGE, k)
    return np.stack(np.meshgrid(a, a, indexing="ij"), -1).reshape(-1, 2), a


def _heights(model: PSOM, points: NDArray[np.float64]) -> NDArray[np.float64]:
    """x3 completed from (x1, x2)."""
    return model.complete(np.c_[points, np.full(len(points), np.nan)]).x[:, 2]


def _largest_step(z: np.ndarray, k: int) -> float:
    """Largest |difference| between neighbours of a k x k grid of values."""
    Z = z.reshape(k, k)
    return float(max(np.abs(np.diff(Z, axis=0)).max(), np.abs(np.diff(Z, axis=1)).max()))


def _rms(pred: np.ndarray, goal: np.ndarray) -> float:
    return float(np.sqrt(np.mean((pred - goal) ** 2)))


# ---------------------------------------------------------------- Fig. 6.2

def _plane_7x7() -> PSOM:
    """The tilted plane of fig-4.5 sampled on a 7x7 lattice (the 3x3 PSOM represents it exactly)."""
    plane = PSOM(surfaces.tilted_plane(), [surfaces.NODES] * 2)
    a = np.linspace(0.0, 1.0, PLANE_NODES)
    S = np.stack(np.meshgrid(a, a, indexing="ij"), -1)
    return PSOM(plane(S), [a, a], names=["x1", "x2", "x3"])


@experiment("fig-6.2", section="6.3", title="The Local-PSOM procedure: 3x3 sub-grid of a 7x7 "
            "training set", plots=True)
def fig_6_2(ctx: Context) -> Result:
    res = Result()
    full = _plane_7x7()
    local = LocalPSOM(full.weights, full.nodes, subgrid=PLANE_SUBGRID, names=full.names)
    inputs = [0, 2]
    query = np.array([0.37, np.nan, 0.62])
    p = full.metric_weights[inputs]
    flat, _ = ranked_nodes(full.weights.reshape(-1, 3)[:, inputs], query[None, inputs], p[None], 1)
    a_star = np.array(np.unravel_index(flat[0, 0], full.shape))
    first = np.clip(a_star - (PLANE_SUBGRID - 1) // 2, 0, PLANE_NODES - PLANE_SUBGRID)
    comp = local.complete(query)
    window = [full.nodes[v][first[v]:first[v] + PLANE_SUBGRID] for v in range(2)]
    inside = all(window[v][0] - 1e-12 <= comp.s[v] <= window[v][-1] + 1e-12 for v in range(2))
    label = "query (x1, x3) = (0.37, 0.62)"
    for v in range(2):
        res.add(label, f"start node a*_{v + 1} (index)", None, a_star[v])
        res.add(label, f"sub-grid axis {v + 1}: first node index", None, first[v])
        res.add(label, f"s*_{v + 1}", None, comp.s[v])
    res.add(label, "s* inside the sub-grid", None, float(inside))
    res.add(label, "|x2 - (1 - x3)|", None, abs(comp.x[1] - surfaces.plane_x2(0.37, 0.62)))
    k = 6 if ctx.quick else 10
    g = np.linspace(0.0, 1.0, k)
    G = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
    batch = local.complete(np.c_[G[:, 0], np.full(len(G), np.nan), G[:, 1]])
    res.add(f"{k}x{k} grid of (x1, x3)", "max |dx2|", None,
            np.abs(batch.x[:, 1] - surfaces.plane_x2(G[:, 0], G[:, 1])).max())
    res.add(f"{k}x{k} grid of (x1, x3)", "converged", None, np.mean(batch.converged), "fraction")
    res.add(f"{k}x{k} grid of (x1, x3)", "nodes per completion (of 49)", None,
            PLANE_SUBGRID ** 2)
    res.notes += [
        "The tilted plane of fig-4.5 (ours: x2 + x3 = 1 in the unit cube) sampled on a 7x7 "
        "lattice; 3x3 L-PSOM, window centred on the nearest node (Fig. 6.4a).",
        "Inputs (x1, x3), output x2, as in fig-4.5: on our plane x2 = 1 - x3, so the book's "
        "inputs (x2, x3) would leave x1 undetermined.",
        "Start node a*: the nearest reference vector in the input metric (Eq. 8.3 weights), "
        "found by psom._search.ranked_nodes; the sub-grid indices are the window centred on it "
        "and clipped into the lattice. The plane is linear in s, so every sub-grid represents "
        "it exactly: the errors are the search tolerance.",
    ]
    plt = plt_or_none(ctx)
    if plt is not None:
        _figure_6_2(ctx, res, plt, full, query, a_star, first, comp)
    return res


def _figure_6_2(ctx: Context, res: Result, plt: Any, full: PSOM, query: NDArray[np.float64],
                a_star: NDArray[np.intp], first: NDArray[np.intp], comp: Completion) -> None:
    from ..plot import lattice

    sub = np.s_[first[0]:first[0] + PLANE_SUBGRID, first[1]:first[1] + PLANE_SUBGRID]
    window = PSOM(full.weights[sub], [full.nodes[v][first[v]:first[v] + PLANE_SUBGRID]
                                      for v in range(2)], names=full.names)
    W = full.weights.reshape(-1, 3)
    fig = plt.figure(figsize=(13, 3.6))
    ax = fig.add_subplot(141)
    ax.plot(W[:, 0], W[:, 2], ".", color="0.7")
    ax.plot(query[0], query[2], "rx", ms=10)
    ax.plot(*full.weights[tuple(a_star)][[0, 2]], "ks", mfc="none", ms=9)
    ax.set_xlabel("x1")
    ax.set_ylabel("x3")
    ax.set_title("(a) input x and nearest node")
    ax = fig.add_subplot(142)
    S = full.node_points().reshape(-1, 2)
    ax.plot(*S.T, ".", color="0.7")
    ax.plot(*window.node_points().reshape(-1, 2).T, "o", color="C0")
    ax.plot(*S[np.ravel_multi_index(tuple(a_star), full.shape)], "ks", mfc="none", ms=9)
    ax.plot(*comp.s, "r*", ms=10)
    ax.set_xlabel("s1")
    ax.set_ylabel("s2")
    ax.set_title("(b-c) a*, 3x3 sub-grid, s*")
    ax = fig.add_subplot(143, projection="3d")
    lattice(full, [0, 1, 2], ax=ax, color="0.8", nodes=None)
    ax.scatter(*W.T, color="0.7", s=4)
    lattice(window, [0, 1, 2], ax=ax, nodes="lattice", color="C0")
    ax.scatter(*comp.x, color="r", s=30)
    ax.view_init(elev=25, azim=30)
    ax.set_title("(d) w(s*) and the sub-grid in X")
    ax = fig.add_subplot(144)
    lattice(window, [0, 2], ax=ax, nodes="lattice", color="C0")
    ax.plot(W[:, 0], W[:, 2], ".", color="0.7")
    ax.plot(comp.x[0], comp.x[2], "r*", ms=10)
    ax.set_title("(d) projection on (x1, x3)")
    ctx.savefig(fig, "fig-6.2", res)


# ---------------------------------------------------------------- Fig. 6.3, 6.4

def _surface_rows(res: Result, label: str, model: PSOM, T: NDArray[np.float64],
                  goal_T: NDArray[np.float64], G: NDArray[np.float64], goal_G: NDArray[np.float64],
                  k: int) -> NDArray[np.float64]:
    z = _heights(model, G)
    res.add(label, "RMS", None, _rms(_heights(model, T), goal_T))
    res.add(label, "max |error| on the grid", None, np.abs(z - goal_G).max())
    res.add(label, "largest step between grid neighbours", None, _largest_step(z, k))
    return z


def _bell_setting(ctx: Context, lam: float) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                                   NDArray[np.float64], NDArray[np.float64], int,
                                                   NDArray[np.float64]]:
    n_test = 100 if ctx.quick else 500
    k = 41 if ctx.quick else 81
    T = bell.random_points(n_test, rng(ctx, BELL_SALT))
    G, axis = _bell_grid(k)
    return T, bell.bell(T, lam)[:, 0], G, bell.bell(G, lam)[:, 0], k, axis


def _surface_panels(ctx: Context, res: Result, plt: Any, name: str,
                    panels: dict[str, PSOM | None], lam: float) -> None:
    """One 3-D panel per model: the manifold's grid curves (psom.plot.lattice) with the
    samples; a panel whose value is None shows the goal (Eq. 6.1) with the samples."""
    from ..plot import lattice

    cols = 4 if len(panels) > 3 else len(panels)
    rows = -(-len(panels) // cols)
    fig = plt.figure(figsize=(3.6 * cols, 3.3 * rows))
    samples = bell_models(5, lam, ())["PSOM"].weights.reshape(-1, 3)
    for i, (title, model) in enumerate(panels.items()):
        ax = fig.add_subplot(rows, cols, i + 1, projection="3d")
        if model is None:
            G, a = _bell_grid(21)
            A, B = np.meshgrid(a, a, indexing="ij")
            ax.plot_wireframe(A, B, bell.bell(G, lam)[:, 0].reshape(21, 21), lw=0.5)
            ax.scatter(*samples.T, color="k", s=6)
        else:
            lattice(model, [0, 1, 2], ax=ax, lines=21, nodes="points", color="C0", lw=0.5)
        ax.set_zlim(-0.25, 1.1)
        ax.set_title(title, fontsize="small")
    fig.suptitle(f"Gaussian bell, lambda = {lam}, 5x5 equidistant samples")
    ctx.savefig(fig, name, res)


@experiment("fig-6.3", section="6.3.1", title="Gaussian bell, 5x5 samples: L-PSOM sub-grids "
            "n' = 2, 3, 4", plots=True)
def fig_6_3(ctx: Context) -> Result:
    lam = 0.3
    res = Result()
    T, goal_T, G, goal_G, k, _ = _bell_setting(ctx, lam)
    models = bell_models(5, lam, (2, 3, 4))
    del models["C-PSOM"]
    res.add("goal (Eq. 6.1)", "largest step between grid neighbours", None,
            _largest_step(goal_G, k))
    for name, model in models.items():
        _surface_rows(res, f"{name} of 5x5", model, T, goal_T, G, goal_G, k)
    res.notes += [
        f"lambda = {lam} (Sect. 6.3.1); 5x5 equidistant samples on [-1, 1]^2; inputs (x1, x2), "
        f"output x3. RMS over {len(T)} uniform random test points (the fig-6.6 test set, so "
        "these rows equal its n = 5 rows); max error and steps on a "
        f"{k}x{k} grid.",
        "A continuous mapping changes between grid neighbours by at most its slope times the "
        f"grid spacing ({2 / (k - 1):.3f}); compare with the goal's own largest step. n' = 2 and "
        "4 move the window with s* (continuous, Fig. 6.3d, f); n' = 3 keeps the window centred "
        "on the nearest node and jumps where that node changes (Fig. 6.3e = 6.4a).",
    ]
    plt = plt_or_none(ctx)
    if plt is not None:
        panels = {"goal (a), 5x5 samples (b)": None, "PSOM (full 5x5)": models["PSOM"]}
        panels.update({f"L-PSOM {w}x{w} of 5x5": models[f"L-PSOM n'={w}"] for w in (2, 3, 4)})
        _surface_panels(ctx, res, plt, "fig-6.3", panels, lam)
    return res


#: Fig. 6.4: the three selection rules of an odd sub-grid (psom._local.SELECTIONS).
SELECTION_RULES = {"centred (a)": "centred", "lower (b)": "lower", "upper (c)": "upper"}


@experiment("fig-6.4", section="6.3.2", title="Gaussian bell: three 3x3 sub-grid selection "
            "rules", plots=True)
def fig_6_4(ctx: Context) -> Result:
    lam = 0.3
    res = Result()
    T, goal_T, G, goal_G, k, _ = _bell_setting(ctx, lam)
    base = bell_models(5, lam, ())["PSOM"]
    models = {name: LocalPSOM(base.weights, base.nodes, subgrid=3, selection=rule)
              for name, rule in SELECTION_RULES.items()}
    heights = {}
    for name, model in models.items():
        label = f"L-PSOM 3x3 of 5x5, {name}"
        z = heights[name] = _surface_rows(res, label, model, T, goal_T, G, goal_G, k)
        # The grid is symmetric about the origin: its reversed flat order is the point -x.
        res.add(label, "max |x3(x) - x3(-x)| (point symmetry)", None, np.abs(z - z[::-1]).max())
    res.add("lower (b) against upper (c)", "max |lower(x) - upper(-x)| (mirror images)", None,
            np.abs(heights["lower (b)"] - heights["upper (c)"][::-1]).max())
    res.add("goal (Eq. 6.1)", "largest step between grid neighbours", None,
            _largest_step(goal_G, k))
    res.notes += [
        f"lambda = {lam}, the 5x5 samples of fig-6.3; RMS over the fig-6.6 test points, the "
        f"other rows on a {k}x{k} grid symmetric about the origin.",
        "Rules (psom.LocalPSOM selection=): 'centred' fixes the window on the nearest node; "
        "'lower' / 'upper' keep s* in the upper / lower of the two centre intervals of the "
        "window (Fig. 6.4b, c). The bell is point-symmetric, so a symmetric rule would give "
        "0 in the symmetry row: the continuous rules pay for continuity with asymmetry, and "
        "mirror each other (last row ~ 0).",
    ]
    plt = plt_or_none(ctx)
    if plt is not None:
        _surface_panels(ctx, res, plt, "fig-6.4", {f"3x3 of 5x5, {name}": m
                                                   for name, m in models.items()}, lam)
    return res


# ---------------------------------------------------------------- Fig. 6.7

@experiment("fig-6.7", section="6.5.1", title="Gaussian bell, 5x5 samples: PSOM, C-PSOM and "
            "2x2 L-PSOM against the goal", plots=True)
def fig_6_7(ctx: Context) -> Result:
    lam = 0.5
    res = Result()
    T, goal_T, G, goal_G, k, _ = _bell_setting(ctx, lam)
    models = bell_models(5, lam, (2,))
    # The margin: outside the square of the inner nodes (+-0.5), where the outer lattice
    # intervals are and a global polynomial oscillates most.
    margin = np.max(np.abs(G), axis=1) > 0.5
    for name, model in models.items():
        label = f"{name} 5x5" if name != "L-PSOM n'=2" else "L-PSOM 2x2 of 5x5"
        z = _heights(model, G)
        res.add(label, "RMS", None, _rms(_heights(model, T), goal_T))
        res.add(label, "max |error| in the margin (|x|_inf > 0.5)", None,
                np.abs(z - goal_G)[margin].max())
        res.add(label, "max |error| inside (|x|_inf <= 0.5)", None,
                np.abs(z - goal_G)[~margin].max())
        res.add(label, "largest overshoot above the goal in the margin", None,
                (z - goal_G)[margin].max())
        res.add(label, "largest undershoot below the goal in the margin", None,
                (goal_G - z)[margin].max())
    res.notes += [
        f"lambda = {lam} (Sect. 6.5.1); the same 5x5 equidistant samples for all three; "
        "C-PSOM: the samples placed at Chebyshev node positions in S (Sect. 6.5.1); L-PSOM: "
        "2x2 window that moves with s* (continuous).",
        f"RMS over the fig-6.6 test points (equal to its n = 5 rows); the other rows on a "
        f"{k}x{k} grid. Margin: the outer lattice intervals, |x1| or |x2| > 0.5.",
    ]
    plt = plt_or_none(ctx)
    if plt is not None:
        panels = {"(a) goal, 5x5 samples": None, "(b) L-PSOM 2x2 of 5x5": models["L-PSOM n'=2"],
                  "(c) PSOM, equidistant nodes": models["PSOM"],
                  "(d) C-PSOM, Chebyshev nodes": models["C-PSOM"]}
        _surface_panels(ctx, res, plt, "fig-6.7", panels, lam)
    return res
