"""Per-query completion time of a 3-of-n Local-PSOM (m = 3) for n = 5, 7, 11, 15, both engines.

The L-PSOM's search runs on a 3^3 sub-grid whatever n is; only the nearest-node
look-up grows with the n^3 nodes. Prints microseconds per completion for the NumPy
engine and the compiled engine (psom's C++ core), measured side by side, their ratio, the
ratio to n = 5 (target: flat within 1.5x), and the largest difference of the answers
(the engines agree to rounding). Run: python benchmarks/bench_local.py
"""

from __future__ import annotations

import time

import numpy as np

from psom._local import LocalPSOM

B = 4000
REPEATS = 3


def target(q):
    return np.stack([np.sin(q[:, 0]) * np.cos(q[:, 1]), np.cos(q[:, 0] + q[:, 2]),
                     q[:, 0] * q[:, 1] - np.sin(q[:, 2])], axis=1)


def per_query_us(model, X: np.ndarray, engine: str):
    model.complete(X[:100], engine=engine)  # warm caches (and the compiled kernels)
    best = np.inf
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        result = model.complete(X, engine=engine)
        best = min(best, time.perf_counter() - t0)
    return 1e6 * best / X.shape[0], result


def main() -> None:
    engines = ["numpy", "compiled"]
    rng = np.random.default_rng(0)
    q = rng.uniform(-0.95, 0.95, (B, 3))
    X = np.c_[np.full((B, 3), np.nan), target(q)]
    print(f"3-of-n L-PSOM, m = 3, inverse (3 inputs), batch {B}, best of {REPEATS}")
    first = {}
    for n in (5, 7, 11, 15):
        model = LocalPSOM.from_function(target, [(-1.0, 1.0)] * 3, [n] * 3, subgrid=3)
        runs = {engine: per_query_us(model, X, engine) for engine in engines}
        line = f"n = {n:2d} ({n ** 3:5d} nodes):"
        for engine, (t, result) in runs.items():
            first.setdefault(engine, t)
            line += (f" {engine} {t:7.2f} us/query (ratio to n = 5: {t / first[engine]:.2f}, "
                     f"matched {np.mean(result.success):.1%});")
        if len(engines) == 2:
            (t0, a), (t1, b) = runs["numpy"], runs["compiled"]
            line += f" numpy / compiled {t0 / t1:.1f}x, max |dx| {np.abs(a.x - b.x).max():.1e}"
        print(line)


if __name__ == "__main__":
    main()
