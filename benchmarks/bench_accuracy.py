"""Forward accuracy from the same samples, psom against its peers, side by side (issue 21).

Two smooth maps: the tool position of a spatial 3-joint arm (mm) and a smooth 4-input
function. For each budget n^m samples, on the grid and scattered (uniform in the same box),
every model is fitted to the same samples and scored on the same random test points
inside the samples' box (RMS and max error of the outputs), with its fit and per-point
query time:

- psom: the Chebyshev lattice PSOM (grid only; its own Chebyshev nodes, the budget's
  count), `psom.fit` with a smoothed lattice, `psom.KernelPSOM`, and `psom.fit(method="auto")`;
- scipy `RBFInterpolator` (thin plate; Gaussian with its shape chosen by 5-fold CV on the
  training samples), `RegularGridInterpolator` (linear, cubic; grid only);
- scikit-learn `GaussianProcessRegressor` (anisotropic Matern 5/2 + constant, its own
  marginal-likelihood fit) and `MLPRegressor`.

The lattice PSOM is sampled at Chebyshev nodes (what psom recommends); every other model
of the grid rows gets the equidistant grid. The last lines: the inverse single-query
latency of a kernel manifold with 729 centres (3^6 samples) through a prepared mapping,
and of the lattice PSOM of the same samples.

Run: ``python benchmarks/bench_accuracy.py [--budgets 3 4] [--test 2000] [--mlp]``
(the default budgets run in about a minute on a quiet 2-core machine; add 5 for 5^m).
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

import psom


def arm(q: np.ndarray) -> np.ndarray:
    """A spatial 3-joint arm (base yaw, shoulder and elbow pitch): the tool position, mm."""
    l1, l2, h = 400.0, 300.0, 200.0
    r = l1 * np.cos(q[:, 1]) + l2 * np.cos(q[:, 1] + q[:, 2])
    z = h + l1 * np.sin(q[:, 1]) + l2 * np.sin(q[:, 1] + q[:, 2])
    return np.stack([r * np.cos(q[:, 0]), r * np.sin(q[:, 0]), z], axis=1)


def smooth4(s: np.ndarray) -> np.ndarray:
    return np.column_stack([np.sin(s[:, 0] + 0.5 * s[:, 1]) * np.exp(0.3 * s[:, 2])
                            + 0.2 * s[:, 3] ** 2, np.cos(s[:, 1] * s[:, 3]) + 0.1 * s[:, 0]])


MAPS = {"arm3": (arm, np.array([[-1.0, 1.0], [0.2, 1.2], [0.3, 1.8]])),
        "smooth4": (smooth4, np.array([[0.0, 1.0]] * 4))}


def timed(f, *a):
    t = time.perf_counter()
    out = f(*a)
    return out, time.perf_counter() - t


def tuned_gaussian_rbf(S: np.ndarray, Y: np.ndarray):
    """scipy's Gaussian RBF with epsilon chosen by 5-fold CV on the training samples."""
    from scipy.interpolate import RBFInterpolator

    scale = (S.max(0) - S.min(0))
    Sn = S / scale
    order = np.random.default_rng(0).permutation(len(S))
    folds = [order[i::5] for i in range(5)]
    spacing = len(S) ** (-1 / S.shape[1])
    best = None
    for eps in 1.0 / (spacing * np.geomspace(0.5, 24, 12)):
        err = 0.0
        try:
            for test in folds:
                train = np.setdiff1d(order, test)
                f = RBFInterpolator(Sn[train], Y[train], kernel="gaussian", epsilon=eps,
                                    degree=1)
                err += np.sum((f(Sn[test]) - Y[test]) ** 2)
        except np.linalg.LinAlgError:
            continue
        if np.isfinite(err) and (best is None or err < best[0]):
            best = (err, eps)
    f = RBFInterpolator(Sn, Y, kernel="gaussian", epsilon=best[1], degree=1)
    return lambda T: f(T / scale)


def peers(S, Y, grid_axes, mlp):
    from scipy.interpolate import RBFInterpolator, RegularGridInterpolator
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import ConstantKernel, Matern

    out = {}
    scale = S.max(0) - S.min(0)
    f, t = timed(lambda: RBFInterpolator(S / scale, Y, kernel="thin_plate_spline"))
    out["rbf thin plate"] = (lambda T, f=f: f(T / scale), t)
    out["rbf gaussian (CV)"] = timed(tuned_gaussian_rbf, S, Y)
    if grid_axes is not None:
        shape = tuple(a.size for a in grid_axes)
        idx = [np.searchsorted(a, S[:, v]) for v, a in enumerate(grid_axes)]
        V = np.empty(shape + (Y.shape[1],))
        V[tuple(idx)] = Y
        for method in ("linear", "cubic"):
            if method == "cubic" and min(shape) < 4:
                continue
            g, t = timed(lambda method=method: RegularGridInterpolator(grid_axes, V, method=method))
            out[f"grid {method}"] = (g, t)

    def gp():
        k = ConstantKernel() * Matern(length_scale=np.ones(S.shape[1]), nu=2.5)
        mu, sd = Y.mean(0), Y.std(0)
        g = GaussianProcessRegressor(k, alpha=1e-10, normalize_y=False,
                                     n_restarts_optimizer=3, random_state=0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            g.fit(S / scale, (Y - mu) / sd)
        return lambda T: g.predict(T / scale) * sd + mu
    out["sklearn GP"] = timed(gp)
    if mlp:
        from sklearn.neural_network import MLPRegressor

        def net():
            mu, sd = Y.mean(0), Y.std(0)
            n = MLPRegressor((64, 64), max_iter=3000, random_state=0, tol=1e-7)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                n.fit(S / scale, (Y - mu) / sd)
            return lambda T: n.predict(T / scale).reshape(len(T), -1) * sd + mu
        out["sklearn MLP"] = timed(net)
    return out


def psom_models(S, Y, ranges, n, grid, f):
    m = S.shape[1]
    X = np.column_stack([S, Y])
    out = {}
    if grid:
        model, t = timed(lambda: psom.PSOM.from_function(f, ranges, [n] * m, spacing="chebyshev"))
        out["psom lattice (chebyshev)"] = (lambda T, p=model: p(T)[:, m:], t)
    model, t = timed(lambda: psom._fitting.lattice_fit(S, X, [n] * m, "chebyshev",
                                                      smoothing=1e-3))
    out["psom fit (smoothed)"] = (lambda T, p=model: p(T)[:, m:], t)
    model, t = timed(lambda: psom.KernelPSOM(S, X))
    out["psom kernel"] = (lambda T, p=model: p(T)[:, m:], t)
    kernel_family = model.choice.family
    model, t = timed(lambda: psom.fit(S, X, method="auto"))
    out[f"psom auto -> {model.metadata['fit']['method']}"] = (lambda T, p=model: p(T)[:, m:], t)
    return out, kernel_family


def SMOOTH6(q: np.ndarray) -> np.ndarray:
    """The smooth 6-input map of the inverse timing (bench_kernel.py --map smooth6 too)."""
    return np.column_stack([np.sin(q).sum(1), np.cos(q).prod(1), (q ** 2).sum(1),
                            q[:, 0] * q[:, 1] + q[:, 2], q[:, 3] - q[:, 4] * q[:, 5],
                            np.sin(q[:, 0] + q[:, 5])])


def inverse_latency() -> None:
    """Single inverse queries through a prepared mapping: kernel (729 centres) vs lattice."""
    f6 = SMOOTH6
    ranges = [(0.0, 1.0)] * 6
    names = [f"q{i}" for i in range(6)] + [f"y{i}" for i in range(6)]
    rng = np.random.default_rng(1)
    q = rng.uniform(0.2, 0.8, size=(200, 6))
    Y = f6(q)
    for label, make in (("kernel 3^6 (729 centres)", psom.KernelPSOM.from_function),
                        ("lattice 3^6", psom.PSOM.from_function)):
        model = make(f6, ranges, [3] * 6, names=names)
        inv = model.mapping(names[6:], names[:6])
        inv(Y[:1], full_output=True)
        times = []
        for row in Y:
            t = time.perf_counter()
            inv(row[None], full_output=True)
            times.append(time.perf_counter() - t)
        t = time.perf_counter()
        inv(np.repeat(Y, 10, axis=0), full_output=True)
        batch = (time.perf_counter() - t) / (10 * len(Y))
        print(f"  inverse {label:26s} single median {1e6 * np.median(times):7.1f} us   "
              f"batch {1e6 * batch:7.1f} us/query")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--budgets", type=int, nargs="+", default=[3, 4])
    ap.add_argument("--test", type=int, default=2000)
    ap.add_argument("--mlp", action="store_true", help="also the MLP (slow to train)")
    args = ap.parse_args()
    for name, (f, ranges) in MAPS.items():
        m = ranges.shape[0]
        rng = np.random.default_rng(2)
        for n in args.budgets:
            for layout in ("grid", "scattered"):
                if layout == "grid":
                    axes = [np.linspace(lo, hi, n) for lo, hi in ranges]
                    S = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, m)
                else:
                    S = rng.uniform(ranges[:, 0], ranges[:, 1], size=(n ** m, m))
                    axes = None
                Y = f(S)
                box = np.stack([S.min(0), S.max(0)], axis=1)
                T = rng.uniform(box[:, 0], box[:, 1], size=(args.test, m))
                truth = f(T)
                models, family = psom_models(S, Y, ranges, n, layout == "grid", f)
                models.update(peers(S, Y, None if axes is None else tuple(axes), args.mlp))
                print(f"\n{name}, {n}^{m} = {n ** m} samples, {layout} "
                      f"(KernelPSOM chose {family}); error over {args.test} test points")
                print(f"  {'model':30s} {'rms':>10s} {'max':>10s} {'fit s':>8s} {'query us':>9s}")
                rows = []
                for label, (g, t_fit) in models.items():
                    pred, t_q = timed(g, T)
                    e = np.abs(pred - truth)
                    rows.append((label, np.sqrt(np.mean(e ** 2)), e.max(), t_fit,
                                 1e6 * t_q / len(T)))
                for label, rms, mx, t_fit, t_q in rows:
                    print(f"  {label:30s} {rms:10.3g} {mx:10.3g} {t_fit:8.2f} {t_q:9.2f}")
                ref = min(r[1] for r in rows if r[0].startswith(("rbf gaussian", "sklearn GP")))
                auto = next(r[1] for r in rows if r[0].startswith("psom auto"))
                print(f"  psom auto / better of (tuned Gaussian RBF, GP) = {auto / ref:.2f}")
    print("\ninverse single queries (6 outputs given, 6 joints completed):")
    inverse_latency()


if __name__ == "__main__":
    main()
