"""Test RMSE of the scikit-learn estimators on smooth 2-D data, side by side with a GP.

Scattered rows of two smooth functions on [-1, 1]^2 (with and without noise) and a 5x5
grid: PSOMRegressor with the default (n_nodes="auto"), with n_nodes=3 (the former
default), PSOMRegressorCV, and GaussianProcessRegressor (RBF + white noise kernel,
3 optimizer restarts, normalised y). Run: ``python benchmarks/bench_sklearn.py [--seeds 3]``.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, WhiteKernel
from sklearn.model_selection import GridSearchCV, KFold
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler

from psom.sklearn import PSOMRegressor, PSOMRegressorCV

FUNCTIONS = {
    "sin(2 x1) cos(x2)": lambda X: np.sin(2.0 * X[:, 0]) * np.cos(X[:, 1]),
    "arm x": lambda X: np.cos(X[:, 0]) + 0.7 * np.cos(X[:, 0] + X[:, 1]),
}


def models():
    return {
        "PSOMRegressor() auto": PSOMRegressor(extrapolation="ignore"),
        "PSOMRegressor(n_nodes=3)": PSOMRegressor(n_nodes=3, extrapolation="ignore"),
        "PSOMRegressorCV()": PSOMRegressorCV(random_state=0, extrapolation="ignore"),
        "GaussianProcessRegressor": GaussianProcessRegressor(
            RBF(1.0) + WhiteKernel(1e-5), normalize_y=True, n_restarts_optimizer=3,
            random_state=0),
    }


def rmse(model, X, y, T, f) -> tuple[float, float]:
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model.fit(X, y)
        error = float(np.sqrt(np.mean((model.predict(T) - f(T)) ** 2)))
    return error, time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3)
    args = parser.parse_args()
    print(f"{'data':44s} {'model':26s} {'test RMSE (range over seeds)':>30s} "
          f"{'fit+predict s':>14s}")
    for name, f in FUNCTIONS.items():
        for n, noise in ((50, 0.0), (200, 0.0), (200, 0.01)):
            results: dict[str, list[tuple[float, float]]] = {}
            for seed in range(args.seeds):
                rng = np.random.default_rng(seed)
                X = rng.uniform(-1.0, 1.0, (n, 2))
                y = f(X) + noise * rng.standard_normal(n)
                T = rng.uniform(-0.95, 0.95, (2000, 2))
                for label, model in models().items():
                    results.setdefault(label, []).append(rmse(model, X, y, T, f))
            for label, runs in results.items():
                errors, times = np.array(runs).T
                print(f"{name + f', {n} scattered, noise {noise}':44s} {label:26s} "
                      f"{errors.min():13.2e} - {errors.max():9.2e}      "
                      f"{times.min():5.2f}-{times.max():5.2f}")
        # the case: a 5x5 grid, grid search over smoothing in a pipeline
        g = np.linspace(-1.0, 1.0, 5)
        X = np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1).reshape(-1, 2)
        T = np.random.default_rng(0).uniform(-1.0, 1.0, (2000, 2))
        grid = {
            "PSOMRegressor(grid_shape=(5, 5))": make_pipeline(
                StandardScaler(), PSOMRegressor(grid_shape=(5, 5), extrapolation="ignore")),
            "GridSearchCV(smoothing)": GridSearchCV(
                make_pipeline(StandardScaler(),
                              PSOMRegressor(grid_shape=(5, 5), extrapolation="ignore")),
                {"psomregressor__smoothing": [1e-8, 1e-6, 1e-4, 1e-2]},
                cv=KFold(5, shuffle=True, random_state=0), error_score="raise"),
            "GaussianProcessRegressor": GaussianProcessRegressor(
                RBF(1.0) + WhiteKernel(1e-5), normalize_y=True, n_restarts_optimizer=3,
            random_state=0),
        }
        for label, model in grid.items():
            error, seconds = rmse(model, X, f(X), T, f)
            print(f"{name + ', 5x5 grid':44s} {label:26s} {error:13.2e}{'':17s}{seconds:5.2f}")


if __name__ == "__main__":
    main()
