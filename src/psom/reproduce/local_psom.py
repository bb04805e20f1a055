"""Local-PSOM accuracy: Fig. 6.6 (Gaussian bell), Fig. 6.8 (the bell with LLM networks),
Table 6.1 (RLC circuit). The L-PSOM rows of Table 8.3 are in `psom.reproduce.puma`.

Every model is built from the task's samples when the experiment runs; errors are
measured on fixed-seed uniform random test points. Beside the PSOM rows sit the
baselines of `psom.baselines`, fitted on exactly the PSOM's samples.
"""

from __future__ import annotations

from collections.abc import Iterable
from types import ModuleType

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..baselines import BASELINES, nrms
from .._llm import LocalLinearMap
from .._local import LocalPSOM
from .._manifold import PSOM
from ..nodes import chebyshev, equidistant
from ..tasks import bell, rlc
from . import Context, Result, experiment
from ._common import add_baselines, plt_or_none, rng

#: The GP baseline is left out above this many training samples (cubic cost).
RLC_GP_MAX = 700


def bell_models(n: int, lam: float, subgrids: Iterable[int]) -> dict[str, PSOM]:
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
    T = bell.random_points(n_test, rng(ctx, 66))
    X = np.c_[T, np.full(n_test, np.nan)]
    curves: dict[tuple[float, str], list[tuple[int, float]]] = {}
    for lam in (0.3, 0.5):
        goal = bell.bell(T, lam)[:, 0]

        def score(pred: NDArray[np.float64], goal: NDArray[np.float64] = goal) -> float:
            return float(np.sqrt(np.mean((pred[:, 0] - goal) ** 2)))

        for n in ns:
            models = bell_models(n, lam, (2, 3, 4))
            for name, model in models.items():
                out = model.complete(X)
                rms = score(out.x[:, 2:])
                res.add(f"lambda={lam} {name} n={n}", "RMS", None, rms)
                curves.setdefault((lam, name), []).append((n, rms))
            W = models["PSOM"].weights.reshape(-1, 3)
            preds = add_baselines(res, ctx, f"lambda={lam} n={n}", "RMS", score, W[:, :2],
                                  W[:, 2:], T, grid=[equidistant(n, *bell.RANGE)] * 2)
            for name, pred in preds.items():
                curves.setdefault((lam, name), []).append((n, score(pred)))
    rms_at = {(lam, name, n): v for (lam, name), pts in curves.items() for n, v in pts}
    for lam in (0.3, 0.5):
        same3 = abs(rms_at[(lam, "PSOM", 3)] - rms_at[(lam, "C-PSOM", 3)])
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
        "Baselines (rows 'lambda=.. n=.. RBF/RGI/GP/MLP', dashed in the plot): fitted on the "
        "same n x n samples, (x1, x2) -> x3; RGI is cubic from n = 4 on, linear for n = 3"
        + ("; quick mode runs RBF and RGI only." if ctx.quick else "."),
    ]
    plt = plt_or_none(ctx)
    if plt is not None:
        fig, axes = plt.subplots(1, 2, figsize=(11, 4.5), sharey=True)
        for ax, lam in zip(axes, (0.3, 0.5)):
            for (lam_c, name), pts in curves.items():
                if lam_c == lam:
                    n_vals, values = zip(*pts)
                    style = "o-" if "PSOM" in name else "x--"
                    ax.semilogy(n_vals, values, style, label=name, lw=1.5 if "PSOM" in name else 1)
            ax.set_xlabel("n (nodes per axis)")
            ax.set_title(f"Gaussian bell, lambda = {lam}")
            ax.grid(True, which="both", alpha=0.3)
        axes[0].set_ylabel("RMS error of x3")
        axes[1].legend(fontsize="small", ncol=2)
        ctx.savefig(fig, "fig-6.6", res)
    return res


#: Fig. 6.8: the LLM networks of Fritzke (1995) with 3, 15 and 65 units, here on SOM
#: lattices of those sizes (the book's units were placed by Growing Neural Gas).
LLM_LATTICES = ((3,), (5, 3), (13, 5))


def _llm_variants(shape: tuple[int, ...], train_in: ArrayLike, train_out: ArrayLike,
                  seed: int) -> dict[str, LocalLinearMap]:
    """Winner-takes-all LLM and its two soft-max blends, fitted on the same samples."""
    # Soft-max widths: half a unit's share of the square (input blend), half a lattice
    # step (lattice blend, Eq. 3.6 in the index space as Sect. 3.8 describes it).
    units = int(np.prod(shape))
    width = 0.5 * (bell.RANGE[1] - bell.RANGE[0]) / np.sqrt(units)
    return {"LLM": LocalLinearMap(shape, random_state=seed).fit(train_in, train_out),
            "LLM soft-max (lattice)": LocalLinearMap(shape, softmax=0.5, random_state=seed
                                                     ).fit(train_in, train_out),
            "LLM soft-max (input)": LocalLinearMap(shape, softmax=width, blend="input",
                                                   random_state=seed).fit(train_in, train_out)}


@experiment("fig-6.8", section="6.5.2", title="Gaussian bell: LLM networks (3, 15, 65 units) "
            "beside the 5x5 PSOMs", plots=True)
def fig_6_8(ctx: Context) -> Result:
    lam, n, many = 0.5, 5, 100
    n_test = 100 if ctx.quick else 500
    res = Result()
    T = bell.random_points(n_test, rng(ctx, 66))
    goal = bell.bell(T, lam)
    score = lambda pred: float(np.sqrt(np.mean((pred[:, :1] - goal) ** 2)))  # noqa: E731
    models = bell_models(n, lam, (2,))
    surfaces: dict[str, PSOM | LocalLinearMap] = {}
    for name, model in models.items():
        out = model.complete(np.c_[T, np.full(n_test, np.nan)])
        res.add(f"{name} {n}x{n} ({n * n} samples)", "RMS", None, score(out.x[:, 2:]))
        surfaces[f"{name} {n}x{n}"] = model
    W = models["PSOM"].weights.reshape(-1, 3)
    dense = bell.random_points(many * n * n, rng(ctx, 68))
    sample_sets = {f"{n * n} samples": (W[:, :2], W[:, 2:]),
                   f"{many * n * n} samples": (dense, bell.bell(dense, lam))}
    for shape in LLM_LATTICES:
        units = int(np.prod(shape))
        for set_name, (train_in, train_out) in sample_sets.items():
            for name, llm in _llm_variants(shape, train_in, train_out, ctx.seed).items():
                res.add(f"{name} {units} units ({set_name})", "RMS", None,
                        score(llm.predict(T)))
                dense_set = set_name != f"{n * n} samples"
                if dense_set and (name == "LLM" or (units == 65 and "input" in name)):
                    surfaces[f"{name} {units} units, {set_name}"] = llm
    res.notes += [
        f"lambda = {lam} (Sect. 6.5.1, the bell of Fig. 6.7); {n_test} uniform random test "
        "points in [-1, 1]^2 (the same seed as fig-6.6); inputs (x1, x2), output x3.",
        "The book's Fig. 6.8 is reprinted from Fritzke (1995): LLM networks with 3, 15 and 65 "
        f"units trained on {many * n * n} points (100 times the 25 of the 5x5 PSOM), shown as "
        "surfaces without error values, so every book value here is None.",
        "Our LLM (psom.LocalLinearMap, Eq. 3.12) places its units by a SOM on lattices of "
        f"{', '.join('x'.join(map(str, s)) for s in LLM_LATTICES)} (not Growing Neural Gas); "
        "per unit 2 + 3 adaptable values as in the book (15, 75, 325 parameters; the 5x5 "
        "PSOM has 75). Trained on the PSOM's 25 samples and on the 100-times larger set.",
        "Soft-max: 'lattice' blends the units' maps with a Gaussian of width 0.5 lattice steps "
        "around the winner (Eq. 3.6 in index space, Sect. 3.8); 'input' with a Gaussian in "
        "input space of half a unit's share of the square (2 / sqrt(units) / 2); only the "
        "input blend removes the jumps at the cell borders.",
    ]
    plt = plt_or_none(ctx)
    if plt is not None:
        _figure_6_8(ctx, res, plt, lam, surfaces)
    return res


def _figure_6_8(ctx: Context, res: Result, plt: ModuleType, lam: float,
                surfaces: dict[str, PSOM | LocalLinearMap]) -> None:
    """Surface plots: the goal, the 5x5 PSOMs and the winner-takes-all LLMs (Fig. 6.7-6.8)."""
    g = np.linspace(*bell.RANGE, 41)
    G = np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1).reshape(-1, 2)
    panels = {"goal (Eq. 6.1)": bell.bell(G, lam)[:, 0]}
    for name, model in surfaces.items():
        if isinstance(model, LocalLinearMap):
            panels[name] = model.predict(G)[:, 0]
        else:
            panels[name] = model.complete(np.c_[G, np.full(len(G), np.nan)]).x[:, 2]
    cols = 4
    rows = -(-len(panels) // cols)
    fig = plt.figure(figsize=(3.6 * cols, 3.2 * rows))
    for i, (name, z) in enumerate(panels.items()):
        ax = fig.add_subplot(rows, cols, i + 1, projection="3d")
        ax.plot_surface(G[:, 0].reshape(41, 41), G[:, 1].reshape(41, 41), z.reshape(41, 41),
                        cmap="viridis", rstride=1, cstride=1, linewidth=0)
        ax.set_zlim(-0.2, 1.1)
        ax.set_title(name, fontsize="small")
    fig.suptitle(f"Gaussian bell, lambda = {lam}: PSOMs from 25 samples, LLMs from 2500")
    ctx.savefig(fig, "fig-6.8", res)


def rlc_model(n: int, subgrid: int | None, coordinates: str) -> PSOM:
    """C-PSOM (``subgrid`` None) or L-PSOM on the n^4 Chebyshev samples of the RLC task, node
    coordinates at the Chebyshev positions ("chebyshev") or equidistant ("equidistant")."""
    base = PSOM.from_function(rlc.impedance, rlc.RANGES, [n] * 4, spacing="chebyshev",
                              names=rlc.NAMES)
    # With the Chebyshev positions as coordinates the sampled ranges are the domain (the
    # outer nodes lie inside them); equidistant index coordinates have only the node box.
    nodes, domain = (base.nodes, rlc.RANGES) if coordinates == "chebyshev" else (None, None)
    if subgrid is None:
        return PSOM(base.weights, nodes, names=rlc.NAMES, domain=domain)
    return LocalPSOM(base.weights, nodes, subgrid=subgrid, names=rlc.NAMES, domain=domain)


@experiment("table-6.1", section="6.6", title="RLC circuit: C-PSOM and L-PSOM, Z and Phi RMS")
def table_6_1(ctx: Context) -> Result:
    book = {("C-PSOM", 3, None): (243, 31, 0.51, 0.43), ("C-PSOM", 4, None): (130, 25, 0.24, 0.34),
            ("L-PSOM", 5, 3): (61, 25, 0.11, 0.34), ("L-PSOM", 7, 3): (25, 19, 0.046, 0.25)}
    if ctx.quick:
        book = {k: v for k, v in book.items() if k[1] <= 5}
    n_test = 200 if ctx.quick else 1000
    res = Result()
    T = rlc.sample_inputs(n_test, rng(ctx, 61))
    goal = rlc.impedance(T)
    X = np.c_[T, np.full((n_test, 2), np.nan)]
    spread = goal.std(axis=0)
    for (kind, n, sub), values in book.items():
        for coords in ("chebyshev", "equidistant"):
            out = rlc_model(n, sub, coords).complete(X)
            rms = np.sqrt(np.mean((out.x[:, 4:] - goal) ** 2, axis=0))
            size = f"{n}" if sub is None else f"{sub} of {n}"
            label = f"{kind} {size} ({coords} node coords)"
            res.add(label, "Z-RMS", values[0], rms[0], "ohm")
            res.add(label, "Phi-RMS", values[1], rms[1], "deg")
            res.add(label, "Z-NRMS", values[2], rms[0] / spread[0])
            res.add(label, "Phi-NRMS", values[3], rms[1] / spread[1])
            res.add(label, "converged", None, out.converged.mean(), "fraction")
    for n in sorted({k[1] for k in book}):
        _rlc_baselines(res, ctx, n, T, goal)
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
        ("default search margin (0.1 of the domain span): measured against the margin 1.0 used "
         "before, the same RMS in every row but '4 (equidistant node coords)', which improves "
         "(Z 88 -> 78); with Chebyshev node coordinates the domain is the sampled ranges."),
        "MARS row: the book's reference value only; MARS is not run here (measured = nan).",
        "Baselines ('n^4 samples RBF/RGI/GP/MLP'): fitted on the n^4 Chebyshev samples of the "
        "PSOM rows with that n, (R, L, C, f) -> (Z, Phi); RGI cubic from n = 4 on; GP only up "
        f"to {RLC_GP_MAX} samples (its O(N^3) fit of 7^4 = 2401 would take minutes). The GP's "
        "NRMS near 1 is a real failure of a stationary kernel here: Phi jumps by 180 deg across "
        "the resonance, the fitted length scales collapse and between the samples it predicts "
        "about the mean (fitting Z alone gives 0.4-0.66, Phi alone stays near 1)"
        + ("; quick mode runs RBF and RGI only." if ctx.quick else "."),
    ]
    return res


def _rlc_baselines(res: Result, ctx: Context, n: int, T: NDArray[np.float64],
                   goal: NDArray[np.float64]) -> None:
    """Baseline rows on the n^4 Chebyshev samples that the PSOM rows with this n use."""
    W = PSOM.from_function(rlc.impedance, rlc.RANGES, [n] * 4, spacing="chebyshev").weights
    W = W.reshape(-1, 6)
    grid = [chebyshev(n, lo, hi) for lo, hi in rlc.RANGES]
    methods = [m for m in BASELINES if m != "GP" or len(W) <= RLC_GP_MAX]
    label = f"{n}^4 samples"
    preds = add_baselines(res, ctx, label, "Z-NRMS", lambda p: nrms(p[:, 0], goal[:, 0]),
                          W[:, :4], W[:, 4:], T, grid=grid, methods=methods)
    for name, pred in preds.items():
        res.add(f"{label} {name}", "Phi-NRMS", None, nrms(pred[:, 1], goal[:, 1]))
