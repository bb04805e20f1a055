"""Ambiguity, discontinuity and multiple minima: Fig. 5.6, 5.9, 5.10 (Sect. 5.3, 5.6), Fig. 6.1.

The book draws these small examples without coordinates; ours are stated in the notes.
The quantities are the ones the figures illustrate: how two topologies compatible with
the same six points split the input space into inter- and extrapolation regions (5.6),
where and how far the best match s* jumps along a sweep of inputs (5.9, 5.10), and how
many queries of a sweep a single start and the multi-start technique answer correctly (6.1).
"""

from __future__ import annotations

import numpy as np

from .._manifold import PSOM
from . import Context, Result, experiment
from ._common import plt_or_none

#: A completion counts as an exact (compatible) solution below this cost E(s*).
EXACT_COST = 1e-10


# ---------------------------------------------------------------- Fig. 5.6

#: Six points in X_in = R^2 around a ring (ours): two 3x2 node assignments are compatible.
RING = np.array([(1.6, 0.0), (0.9, 0.9), (-0.7, 0.8), (-1.5, 0.1), (-0.8, -0.9), (0.7, -0.8)])
#: The two assignments (Fig. 5.6b, c): rows of node pairs, ring indices.
TOPOLOGIES = {"topology b": [[0, 5], [1, 4], [2, 3]], "topology c": [[1, 0], [2, 5], [3, 4]]}


def _ring_outputs(points: np.ndarray) -> np.ndarray:
    """Two output components of our example: a quadratic and a linear function of (x1, x2)."""
    x1, x2 = points[..., 0], points[..., 1]
    return np.stack([0.25 * x1 ** 2 + x2, x1 + 2.0 * x2], axis=-1)


def _ring_models() -> dict[str, PSOM]:
    W = np.concatenate([RING, _ring_outputs(RING)], axis=1)
    nodes = [np.linspace(0.0, 1.0, 3), np.linspace(0.0, 1.0, 2)]
    return {name: PSOM(W[np.array(rows)], nodes, names=["x1", "x2", "quadratic", "linear"])
            for name, rows in TOPOLOGIES.items()}


@experiment("fig-5.6", section="5.3", title="Two topologies for six points: inter- and "
            "extrapolation regions", plots=True)
def fig_5_6(ctx: Context) -> Result:
    res = Result()
    models = _ring_models()
    k = 41 if ctx.quick else 121
    lo, hi = RING.min(axis=0) - 0.5, RING.max(axis=0) + 0.5
    axes = [np.linspace(lo[v], hi[v], k) for v in range(2)]
    G = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 2)
    cell = np.prod((hi - lo) / (k - 1))
    X = np.c_[G, np.full((len(G), 2), np.nan)]
    out = {name: model.complete(X, margin=None) for name, model in models.items()}
    inner = {}
    for name, comp in out.items():
        exact = comp.cost < EXACT_COST
        inner[name] = exact & ~comp.extrapolated
        res.add(name, "interpolation region area (s* in the node box)", None,
                inner[name].sum() * cell, "units^2")
        res.add(name, "extrapolation region area (exact s* outside the node box)", None,
                (exact & comp.extrapolated).sum() * cell, "units^2")
        res.add(name, "no exact solution found", None, np.mean(~exact), "fraction of window")
    b, c = (inner[name] for name in TOPOLOGIES)
    res.add("both topologies", "area interpolated by both", None, (b & c).sum() * cell, "units^2")
    res.add("both topologies", "area interpolated by exactly one", None, (b ^ c).sum() * cell,
            "units^2")
    xb, xc = (out[name].x for name in TOPOLOGIES)
    both = b & c
    gap = np.abs(xb[:, 2] - xc[:, 2])
    worst = np.flatnonzero(both)[np.argmax(gap[both])]
    res.add(f"query ({G[worst, 0]:.2f}, {G[worst, 1]:.2f}) (largest difference where both "
            "interpolate)", "|quadratic(b) - quadratic(c)|", None, gap[worst])
    query = np.r_[RING.mean(axis=0), np.nan, np.nan]
    at_centre = [models[name].complete(query, margin=None) for name in TOPOLOGIES]
    for name, comp in zip(TOPOLOGIES, at_centre):
        res.add(f"{name}, query at the centroid of the six points", "quadratic output", None,
                comp.x[2])
        res.add(f"{name}, query at the centroid of the six points", "s*", None,
                float(np.linalg.norm(comp.s)))
    truth = _ring_outputs(G[both])
    for name, x in zip(TOPOLOGIES, (xb, xc)):
        res.add(f"{name}, where both interpolate", "RMS error of the quadratic output", None,
                np.sqrt(np.mean((x[both, 2] - truth[:, 0]) ** 2)))
    exact = (out["topology b"].cost < EXACT_COST) & (out["topology c"].cost < EXACT_COST)
    res.add("both topologies, where both find an exact s*", "max |linear(b) - linear(c)|", None,
            np.abs(xb[exact, 3] - xc[exact, 3]).max())
    res.notes += [
        "Six points of ours on an irregular ring around the origin (the book gives no "
        "coordinates); a 3x2 PSOM (nodes 0, 1/2, 1 by 0, 1) takes them as three node pairs, "
        "and two neighbouring choices of the pairs (topologies b and c) are both free of folds.",
        "Outputs (ours): quadratic = x1^2 / 4 + x2 and linear = x1 + 2 x2 at the six points. A "
        "linear output is reproduced identically by every compatible topology wherever s* is "
        "exact (w(s) is then the same polynomial of x(s) as the output), so only the "
        "quadratic output tells the topologies apart; the 'max |linear(b) - linear(c)|' row "
        "checks that.",
        f"The regions are measured on a {k}x{k} grid over the points' bounding box widened by "
        "0.5 on each side, inputs (x1, x2), unbounded search (margin None). Interpolation: "
        "exact solution (cost < 1e-10) with s* in the node box; extrapolation: exact with s* "
        "outside it.",
        "'s*' rows give |s*| (distance from the lattice origin), to show that the same input "
        "gets different lattice coordinates.",
    ]
    plt = plt_or_none(ctx)
    if plt is not None:
        from ..plot import lattice

        fig, axes_ = plt.subplots(1, 3, figsize=(13, 4))
        axes_[0].plot(*RING.T, "ko")
        for i, p in enumerate(RING):
            axes_[0].annotate(str(i + 1), p, textcoords="offset points", xytext=(4, 4))
        axes_[0].set_title("(a) six data points in X_in")
        for ax, (name, model) in zip(axes_[1:], models.items()):
            ax.contourf(*np.meshgrid(*axes, indexing="ij"), inner[name].reshape(k, k),
                        levels=[0.5, 1.5], colors=["0.85"])
            lattice(model, [0, 1], ax=ax, extend=0.5, nodes="lattice", color="C0")
            ax.plot(*query[:2], "rx", ms=10)
            ax.set_xlim(lo[0], hi[0])
            ax.set_ylim(lo[1], hi[1])
            ax.set_title(f"{name}: interpolation region (grey)")
        for ax in axes_:
            ax.set_aspect("equal")
        ctx.savefig(fig, "fig-5.6", res)
    return res


# ---------------------------------------------------------------- Fig. 5.9

#: The arch of Fig. 5.9 (ours): four nodes in (x1, x2), and an output x3 that grows along s.
ARCH = np.array([(-1.0, 0.0, 0.0), (-0.3, 1.0, 1.0), (0.3, 1.0, 2.0), (1.0, 0.0, 3.0)])


def _largest_step(s: np.ndarray) -> tuple[float, int]:
    steps = np.abs(np.diff(s))
    i = int(np.argmax(steps))
    return float(steps[i]), i


#: Euclidean distance in (x1, x2): the book's "closest point" (the default metric of Eq. 8.3
#: would scale x1 by its span of 2).
ARCH_METRIC = np.array([1.0, 1.0, 0.0])


def _global_best(model: PSOM, X: np.ndarray, margin: float) -> np.ndarray:
    """s* of the lowest-cost solution of each query among all local minima found."""
    found = model.solutions(X, ARCH_METRIC, tol=1e6, margin=margin)
    return np.array([sol.s[0] for sol in found])


def _tie_gap(model: PSOM, height: float) -> float:
    """On the symmetry axis: the distance between the two nearest points of the arch, 0 if one."""
    found = model.solutions([0.0, height, np.nan], ARCH_METRIC, tol=1e6, margin=0.5)
    tied = found.s[found.cost <= found.cost[0] * (1 + 1e-6) + 1e-15, 0]
    return float(tied.max() - tied.min())


@experiment("fig-5.9", section="5.6", title="Over-specified input: the best match jumps between "
            "the branches of an arch", plots=True)
def fig_5_9(ctx: Context) -> Result:
    res = Result()
    model = PSOM(ARCH, names=["x1", "x2", "x3"])
    # an even count: no sweep point on the symmetry axis, where the two branches tie and
    # rounding would pick the side of the jump
    n = 80 if ctx.quick else 300
    x1 = np.linspace(-1.5, 1.5, n)
    x1 = 0.5 * (x1 - x1[::-1])  # exactly symmetric: the step across the axis has midpoint 0
    heights = (0.3, 0.7, 1.1) if ctx.quick else (0.1, 0.3, 0.5, 0.7, 0.9, 1.1)
    # The apex's centre of curvature: below it the nearest point of the arch is not unique on
    # the symmetry axis, so the sweep's best match has to jump there.
    apex = np.zeros((1, 1))
    d2 = model.hessian(apex, [1])[0, 0, 0, 0]
    dx = model.jacobian(apex, [0])[0, 0, 0]
    centre = model(apex, [1])[0, 0] - dx ** 2 / abs(d2)
    res.add("arch apex", "height of the centre of curvature", None, centre)
    sweeps = {}
    for h in heights:
        X = np.c_[x1, np.full(n, h), np.full(n, np.nan)]
        # the standard search from the nearest node alone (no NEAREST retries)
        comp = model.complete(X, ARCH_METRIC, margin=0.5, retries=0)
        best = _global_best(model, X, 0.5)[:, 0]
        label = f"sweep x2 = {h:g}"
        for kind, s in (("nearest-node start", comp.s[:, 0]), ("global best match", best)):
            jump, i = _largest_step(s)
            res.add(f"{label}, {kind}", "largest step of s* between sweep points", None, jump)
            res.add(f"{label}, {kind}", "x1 where it happens", None, 0.5 * (x1[i] + x1[i + 1]))
        res.add(label, "x3 jump of the completion (global best match)", None,
                np.abs(np.diff(model(best[:, None], [2])[:, 0])).max())
        res.add(label, "|s+ - s-| of the equally near best matches at x1 = 0", None,
                _tie_gap(model, h))
        sweeps[h] = (comp, best)
    res.notes += [
        "Arch of ours: four nodes (-1, 0), (-0.3, 1), (0.3, 1), (1, 0) in (x1, x2) on "
        "equidistant nodes in [-1, 1]; a third component x3 = 0, 1, 2, 3 is the output. "
        "Inputs x1 and x2 with the Euclidean metric P = diag(1, 1, 0) (|I| = 2 > m = 1, "
        "over-specified); the sweep runs along "
        f"horizontal lines x2 = const from x1 = -1.5 to 1.5 in {n} steps.",
        "A continuous response moves s* by about (sweep step) / |dx/ds| per step (here "
        f"about {3.0 / (n - 1) / 2:.3f}); a jump moves it across the arch at once. By "
        "symmetry the global best match jumps at x1 = 0 on every line below the apex's centre "
        "of curvature and nowhere above it.",
        "'nearest-node start' is the standard search; 'global best match' is the lowest-cost "
        "of all local minima found by psom.solutions from many starts.",
    ]
    plt = plt_or_none(ctx)
    if plt is not None:
        from ..plot import lattice

        fig, (ax, ax2) = plt.subplots(1, 2, figsize=(10, 4))
        lattice(model, [0, 1], ax=ax, extend=0.15)
        h = heights[1]
        comp, best = sweeps[h]
        W = model(best[:, None])
        ax.plot(x1, np.full(n, h), ":", color="0.4", label="inputs x")
        for i in range(0, n, max(1, n // 30)):
            ax.plot([x1[i], W[i, 0]], [h, W[i, 1]], "-", color="C1", lw=0.5)
        ax.set_title(f"(a) inputs on x2 = {h:g} and their best matches")
        ax.set_aspect("equal")
        for hh, (_, best) in sweeps.items():
            ax2.plot(x1, best, "-", label=f"x2 = {hh:g}")
        ax2.set_xlabel("input x1")
        ax2.set_ylabel("s* (global best match)")
        ax2.set_title("(b) s* along each sweep")
        ax2.legend(fontsize="small")
        ctx.savefig(fig, "fig-5.9", res)
    return res


# ---------------------------------------------------------------- Fig. 5.10

def s_curve(shift: float) -> PSOM:
    """Four nodes on the diagonal (i, i), i = 0..3, the middle two moved by -+ ``shift`` in x1.

    ``shift`` = 1 is the S-curve of Fig. 6.1 (and of the multi-start doctests).
    """
    W = np.array([[0.0, 0.0], [1.0 + shift, 1.0], [2.0 - shift, 2.0], [3.0, 3.0]])
    return PSOM(W, names=["x1", "x2"])


def _slope_min(model: PSOM, k: int = 401) -> float:
    s = np.linspace(model.nodes[0][0], model.nodes[0][-1], k)[:, None]
    return float(model.jacobian(s, [0])[:, 0, 0].min())


def _critical_shift(tol: float = 1e-6) -> float:
    """The smallest shift at which dx1/ds reaches 0 somewhere in the node box (bisection)."""
    lo, hi = 0.0, 1.0
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _slope_min(s_curve(mid)) > 0 else (lo, mid)
    return 0.5 * (lo + hi)


def _fold_crossings(model: PSOM, x1: np.ndarray, s: np.ndarray, k: int = 64) -> np.ndarray:
    """Per sweep step: does the manifold between s*_i and s*_i+1 leave [x1_i, x1_i+1]?

    A continuous response moves along the curve, whose x1 stays between the two inputs; a
    jump skips over a fold, where x1(s) goes back.
    """
    t = np.linspace(0.0, 1.0, k)
    path = s[:-1, None] + (s[1:] - s[:-1])[:, None] * t[None, :]
    along = model(path[..., None], [0])[..., 0]
    lo = np.minimum(x1[:-1], x1[1:])[:, None]
    hi = np.maximum(x1[:-1], x1[1:])[:, None]
    # exact solutions (cost < EXACT_COST) match x1 to about 1e-5
    slack = 1e-4 * (x1[-1] - x1[0])
    return np.any((along < lo - slack) | (along > hi + slack), axis=1)


def _continuation(model: PSOM, X: np.ndarray) -> np.ndarray:
    """s* along a sweep, each search started at the previous best match (Sect. 6.1)."""
    s = np.empty(len(X))
    prev = None
    for i, x in enumerate(X):  # sequential by definition: each start is the last answer
        comp = model.complete(x, s0=prev, margin=0.5, restarts=3, restart_tol=EXACT_COST)
        s[i] = comp.s[0]
        prev = comp.s
    return s


@experiment("fig-5.10", section="5.6", title="From a continuous to a discontinuous response: "
            "the S-shaped four-node PSOM", plots=True)
def fig_5_10(ctx: Context) -> Result:
    res = Result()
    n = 121 if ctx.quick else 301
    shifts = np.round(np.arange(0.0, 1.0001, 0.25 if ctx.quick else 0.1), 10)
    x1 = np.linspace(0.0, 3.0, n)
    X = np.c_[x1, np.full(n, np.nan)]
    critical = _critical_shift()
    res.add("vertical tangent (min dx1/ds = 0)", "critical shift", None, critical)
    first: dict[str, float] = {}
    curves = {}
    for shift in shifts:
        model = s_curve(shift)
        standard = model.complete(X, margin=0.5, restarts=3, restart_tol=EXACT_COST)
        responses = {"multi-start from the nearest node": standard.s[:, 0],
                     "continuation (previous s* first)": _continuation(model, X)}
        for kind, s in responses.items():
            jumps = _fold_crossings(model, x1, s)
            steps = np.abs(np.diff(s))
            size = float(steps[jumps].max()) if jumps.any() else 0.0
            # the curves are point-symmetric: two jumps can be equally large up to rounding;
            # the first of them (smallest x1) is reported
            largest = jumps & (steps >= size * (1.0 - 1e-9))
            where = (float(0.5 * (x1[:-1] + x1[1:])[largest][0]) if jumps.any()
                     else float("nan"))
            label = f"shift {shift:.2f}, {kind}"
            res.add(label, "jump of s*", None, size)
            res.add(label, "x1 of the jump", None, where)
            if jumps.any():
                first.setdefault(kind, shift)
        res.add(f"shift {shift:.2f}", "min dx1/ds", None, _slope_min(model))
        res.add(f"shift {shift:.2f}", "exact after 3 restarts", None,
                np.mean(standard.cost < EXACT_COST), "fraction")
        curves[shift] = (model, responses)
    for kind in ("multi-start from the nearest node", "continuation (previous s* first)"):
        res.add(kind, "first shift of the sweep with a jump", None,
                first.get(kind, float("nan")))
    res.notes += [
        "Nodes (0, 0), (1 + shift, 1), (2 - shift, 2), (3, 3) on equidistant nodes in [-1, 1] "
        "(ours; shift 1 is the curve of Fig. 6.1); input x1, output x2 (P = diag(1, 0)); "
        f"the sweep runs over x1 in [0, 3] in {n} steps, shifts in steps of "
        f"{shifts[1] - shifts[0]:.2f}.",
        "A jump is a sweep step whose two best matches are not joined by the curve within the "
        "step's x1 interval (the response skipped a fold); its size is |delta s*|. Below the "
        "critical shift x1(s) is monotone and every response is continuous.",
        "Two responses, both with up to 3 restarts until the cost is below 1e-10 (a compatible "
        "solution): the standard search from the nearest node, and the continuation that "
        "puts the previous s* at the head of the start list (Sect. 6.1), which follows one "
        "branch until it folds back (hysteresis).",
        "'critical shift' is where min_s dx1/ds first reaches 0 (bisection on the shift, "
        "slope sampled at 401 points).",
    ]
    plt = plt_or_none(ctx)
    if plt is not None:
        from ..plot import lattice

        shown = [shifts[0], shifts[len(shifts) // 2], shifts[-1]]
        fig, axes = plt.subplots(1, len(shown) + 1, figsize=(4 * (len(shown) + 1), 4))
        for ax, shift in zip(axes, shown):
            model, responses = curves[shift]
            lattice(model, [0, 1], ax=ax, extend=0.1)
            s = responses["multi-start from the nearest node"]
            ax.plot(x1, model(s[:, None], [1])[:, 0], ".", ms=2, color="C3", label="x1 -> x2")
            ax.set_title(f"shift {shift:.2f}")
            ax.set_aspect("equal")
        for shift, (_, responses) in curves.items():
            axes[-1].plot(x1, responses["continuation (previous s* first)"], lw=0.8,
                          color=plt.cm.viridis(shift))
        axes[-1].set_xlabel("input x1")
        axes[-1].set_ylabel("s* (continuation)")
        axes[-1].set_title(f"s* per shift (dark 0 .. light 1); critical {critical:.3f}")
        ctx.savefig(fig, "fig-5.10", res)
    return res


# ---------------------------------------------------------------- Fig. 6.1

@experiment("fig-6.1", section="6.1", title="Multi-start technique on the S-shaped PSOM",
            plots=True)
def fig_6_1(ctx: Context) -> Result:
    res = Result()
    model = s_curve(1.0)
    n = 25 if ctx.quick else 200
    x1 = np.linspace(0.0, 3.0, n)
    X = np.c_[x1, np.full(n, np.nan)]
    single = model.complete(X, margin=0.5, retries=0)  # one start: no NEAREST retries
    res.add("single start (nearest node)", "share of the sweep answered exactly", None,
            np.mean(single.cost < EXACT_COST), "fraction")
    for restarts in (1, 3, 7):
        multi = model.complete(X, margin=0.5, restarts=restarts, restart_tol=EXACT_COST)
        res.add(f"multi-start, up to {restarts} restarts", "share of the sweep answered exactly",
                None, np.mean(multi.cost < EXACT_COST), "fraction")
        res.add(f"multi-start, up to {restarts} restarts", "mean LM steps per query", None,
                np.mean(multi.iterations))
    res.add("single start", "mean LM steps per query", None, np.mean(single.iterations))
    found = model.solutions(X, margin=0.5, tol=EXACT_COST)
    counts = np.array([len(sol) for sol in found])
    for k in (1, 2, 3):
        res.add("all solutions (psom.solutions)", f"share of the sweep with {k} solution(s)",
                None, np.mean(counts == k), "fraction")
    several = counts > 1
    res.add("all solutions", "x1 range with several solutions: from", None,
            x1[several].min() if several.any() else float("nan"))
    res.add("all solutions", "x1 range with several solutions: to", None,
            x1[several].max() if several.any() else float("nan"))
    res.notes += [
        "The S-curve of fig-5.10 at shift 1: nodes (0, 0), (2, 1), (1, 2), (3, 3) (ours), "
        f"mappings x1 -> x2 (P = diag(1, 0)) for {n} inputs x1 evenly in [0, 3] (the book "
        "shows about 20).",
        "Exact: cost E(s*) < 1e-10, i.e. one of the compatible solutions; a trapped query "
        "ends in a local minimum with a visible horizontal residual (the cost the book "
        "monitors). Multi-start: psom's restart sequence (each node in distance rank, with "
        "and without the Eq. 5.2 border shift) until the cost is below 1e-10.",
        "All solutions: psom.solutions from the nodes and midpoints, merged when s* agree "
        "within 1e-3 of the span.",
    ]
    plt = plt_or_none(ctx)
    if plt is not None:
        from ..plot import completions, lattice

        multi = model.complete(X, margin=0.5, restarts=7, restart_tol=EXACT_COST)
        fig, axes = plt.subplots(1, 2, figsize=(10, 4.5), sharey=True)
        for ax, comp, title in ((axes[0], single, "(a) single start"),
                                (axes[1], multi, "(b) multi-start")):
            lattice(model, [0, 1], ax=ax, extend=0.1, nodes="points", color="k")
            ax.plot(comp.x[:, 0], comp.x[:, 1], "--", lw=0.6, color="0.5")
            completions(comp, [0, 1], ax=ax, marker="d", s=14)
            ax.set_title(title)
            ax.set_aspect("equal")
        for xi, sol in zip(x1[several], [f for f, c in zip(found, several) if c]):
            axes[1].plot(np.full(len(sol), xi), sol.w[:, 1], ".", color="C3", ms=3)
        axes[1].plot([], [], ".", color="C3", label="all solutions")
        axes[1].legend(fontsize="small", title="status")
        ctx.savefig(fig, "fig-6.1", res)
    return res
