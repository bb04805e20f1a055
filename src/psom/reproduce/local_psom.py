"""Local-PSOM accuracy: Fig. 6.6 (Gaussian bell), Table 6.1 (RLC circuit), Table 8.3 L-PSOM rows.

Every model is built from the task's samples when the experiment runs; errors are
measured on fixed-seed uniform random test points.
"""

from __future__ import annotations

import numpy as np

from ..local import LocalPSOM
from ..manifold import PSOM
from ..nodes import chebyshev
from ..tasks import bell, rlc
from . import Context, Result, experiment

#: s* may leave the node box by this fraction of the span: Chebyshev-sampled data put the
#: outer nodes inside the test range (the RLC test points need up to 1/cos(pi/2n) - 1 =
#: 15% of the half-span for n = 3; index coordinates of a local window need more).
RLC_MARGIN = 1.0


def _rng(ctx: Context, salt: int) -> np.random.Generator:
    return np.random.default_rng([ctx.seed, salt])


def _bell_models(n: int, lam: float, subgrids):
    """PSOM, C-PSOM and L-PSOMs on the same n x n equidistant samples of Eq. 6.1."""
    f = lambda q: bell.bell(q, lam)  # noqa: E731
    base = PSOM.from_function(f, [bell.RANGE] * 2, [n, n])
    models = {"PSOM": base,
              # Sect. 6.5.1: the same equidistant samples, Chebyshev node positions in S.
              "C-PSOM": PSOM(base.weights, [chebyshev(n)] * 2)}
    for w in subgrids:
        if w < n:
            models[f"L-PSOM n'={w}"] = LocalPSOM(base.weights, base.nodes, subgrid=w)
    return models


@experiment("fig-6.6", section="6.5.1", title="Gaussian bell: RMS versus n for PSOM, C-PSOM, "
            "L-PSOM", plots=True)
def fig_6_6(ctx: Context) -> Result:
    ns = (3, 5) if ctx.quick else tuple(range(3, 11))
    n_test = 100 if ctx.quick else 500
    res = Result()
    T = bell.random_points(n_test, _rng(ctx, 66))
    X = np.c_[T, np.full(n_test, np.nan)]
    curves: dict[tuple[float, str], list[tuple[int, float]]] = {}
    for lam in (0.3, 0.5):
        goal = bell.bell(T, lam)[:, 0]
        for n in ns:
            for name, model in _bell_models(n, lam, (2, 3, 4)).items():
                out = model.complete(X)
                rms = float(np.sqrt(np.mean((out.x[:, 2] - goal) ** 2)))
                res.add(f"lambda={lam} {name} n={n}", "RMS", None, rms)
                curves.setdefault((lam, name), []).append((n, rms))
    rms = {(lam, name, n): v for (lam, name), pts in curves.items() for n, v in pts}
    for lam in (0.3, 0.5):
        same3 = abs(rms[(lam, "PSOM", 3)] - rms[(lam, "C-PSOM", 3)])
        res.notes.append(f"lambda={lam}: |RMS(PSOM) - RMS(C-PSOM)| at n=3 is {same3:.2g} (the "
                         "book: they coincide, both node sets are affine images of each other).")
    res.notes += [
        f"{n_test} uniform random test points in [-1, 1]^2, the same for every model; inputs "
        "(x1, x2), output x3; equidistant n x n samples for all models.",
        "C-PSOM: the same samples placed at Chebyshev node positions in S, as Sect. 6.5.1 "
        "describes (for n=3 identical to the PSOM).",
        "L-PSOM: n' = 2 and 4 shift the window to the interval of s*, n' = 3 uses the fixed "
        "window centred on the nearest node (Fig. 6.4a); rows only for n' < n.",
        "The book shows Fig. 6.6 as curves without numbers; compare shapes, not values.",
    ]
    if ctx.plots_dir is not None:
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
        for ax, lam in zip(axes, (0.3, 0.5)):
            for (lam_c, name), pts in curves.items():
                if lam_c == lam:
                    n_vals, values = zip(*pts)
                    ax.semilogy(n_vals, values, "o-", label=name)
            ax.set_xlabel("n (nodes per axis)")
            ax.set_title(f"Gaussian bell, lambda = {lam}")
            ax.grid(True, which="both", alpha=0.3)
        axes[0].set_ylabel("RMS error of x3")
        axes[1].legend()
        ctx.savefig(fig, "fig-6.6", res)
    return res


def _rlc_model(n: int, subgrid: int | None, coordinates: str):
    base = PSOM.from_function(rlc.impedance, rlc.RANGES, [n] * 4, spacing="chebyshev",
                              names=rlc.NAMES)
    nodes = base.nodes if coordinates == "chebyshev" else None
    if subgrid is None:
        return PSOM(base.weights, nodes, names=rlc.NAMES)
    return LocalPSOM(base.weights, nodes, subgrid=subgrid, names=rlc.NAMES)


@experiment("table-6.1", section="6.6", title="RLC circuit: C-PSOM and L-PSOM, Z and Phi RMS")
def table_6_1(ctx: Context) -> Result:
    book = {("C-PSOM", 3, None): (243, 31, 0.51, 0.43), ("C-PSOM", 4, None): (130, 25, 0.24, 0.34),
            ("L-PSOM", 5, 3): (61, 25, 0.11, 0.34), ("L-PSOM", 7, 3): (25, 19, 0.046, 0.25)}
    if ctx.quick:
        book = {k: v for k, v in book.items() if k[1] <= 5}
    n_test = 200 if ctx.quick else 1000
    res = Result()
    T = rlc.sample_inputs(n_test, _rng(ctx, 61))
    goal = rlc.impedance(T)
    X = np.c_[T, np.full((n_test, 2), np.nan)]
    spread = goal.std(axis=0)
    for (kind, n, sub), values in book.items():
        for coords in ("chebyshev", "equidistant"):
            out = _rlc_model(n, sub, coords).complete(X, margin=RLC_MARGIN)
            rms = np.sqrt(np.mean((out.x[:, 4:] - goal) ** 2, axis=0))
            size = f"{n}" if sub is None else f"{sub} of {n}"
            label = f"{kind} {size} ({coords} node coords)"
            res.add(label, "Z-RMS", values[0], rms[0], "ohm")
            res.add(label, "Phi-RMS", values[1], rms[1], "deg")
            res.add(label, "Z-NRMS", values[2], rms[0] / spread[0])
            res.add(label, "Phi-NRMS", values[3], rms[1] / spread[1])
            res.add(label, "converged", None, out.converged.mean(), "fraction")
    res.add("MARS (Friedman 1991, 400 points)", "Z-NRMS", 0.069, float("nan"))
    res.notes += [
        f"{n_test} uniform random test points in R [0, 100] ohm, L [0, 1] H, C [1, 11] uF, "
        "f [20, 280] Hz (Friedman's range; the book's text breaks off after '20 <= f'); "
        "inputs (R, L, C, f), outputs (Z, Phi). NRMS = RMS / standard deviation of the "
        f"target over the test set (std Z = {spread[0]:.0f} ohm, Phi = {spread[1]:.1f} deg).",
        "Training samples at the Chebyshev zeros of each range (Sect. 6.6). Two node "
        "coordinate choices: the Chebyshev positions themselves ('chebyshev'), or "
        "equidistant index positions ('equidistant'). The book's C-PSOM rows match the "
        "first, its L-PSOM rows the second.",
        f"search margin {RLC_MARGIN} (outer samples lie inside the test range).",
        "MARS row: the book's reference value only; MARS is not run here (measured = nan).",
    ]
    return res


@experiment("table-8.3-local", section="8.2",
            title="3-DOF inverse Puma kinematics, L-PSOM rows of Table 8.3")
def table_8_3_local(ctx: Context) -> Result:
    from ..tasks import puma

    book = {4: (6.7, 0.041), 5: (2.4, 0.0059), 7: (1.3, 0.018)}
    if ctx.quick:
        book = {4: book[4]}
    n_test = 50 if ctx.quick else 500
    res = Result()
    problem = puma.puma_problem(3)
    X = problem.queries(problem.sample_angles(n_test, _rng(ctx, 83)))
    for n, (mean_book, nrms_book) in book.items():
        full = problem.build(n)
        for sub in (3,):
            model = LocalPSOM(full.weights, full.nodes, subgrid=sub, names=full.names)
            out = model.complete(X, margin=0.1)
            delta = problem.deviations(problem.angles(out.x), X)["position"]
            err = np.linalg.norm(delta, axis=1)
            label = f"{sub}x{sub}x{sub} L-PSOM of {n}x{n}x{n}"
            res.add(label, "mean position error", mean_book, err.mean(), "mm")
            res.add(label, "NRMS", nrms_book, puma.nrms(delta, X[:, 3:]))
            res.add(label, "max position error", None, err.max(), "mm")
            res.add(label, "converged", None, out.converged.mean(), "fraction")
    res.notes += [
        f"{n_test} random test points (joint angles uniform in the book's ranges, wrist at mid "
        "range, l_z = 0, FGL parameters), the same seed as table-8.3; border-inclusive "
        "equidistant samples; centred 3x3x3 window on the nearest node (Fig. 6.4a).",
        "NRMS = RMS |error| / RMS |goal - mean goal|; the book's NRMS column is not "
        "consistent with its mean errors for these rows (e.g. 1.3 mm with NRMS 0.018, "
        "6.7 mm with 0.041), so compare the mean errors.",
    ]
    return res
