"""Per-query completion time of a 3-of-n Local-PSOM (m = 3) for n = 5, 7, 11, 15.

The L-PSOM's search runs on a 3^3 sub-grid whatever n is; only the nearest-node
look-up grows with the n^3 nodes. Prints microseconds per completion of psom's search (its
C++ core), the ratio to n = 5 (target: flat within 1.5x) and the share matched.
Run: python benchmarks/bench_local.py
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


def per_query_us(model, X: np.ndarray):
    model.complete(X[:100])  # warm caches
    best = np.inf
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        result = model.complete(X)
        best = min(best, time.perf_counter() - t0)
    return 1e6 * best / X.shape[0], result


def main() -> None:
    rng = np.random.default_rng(0)
    q = rng.uniform(-0.95, 0.95, (B, 3))
    X = np.c_[np.full((B, 3), np.nan), target(q)]
    print(f"3-of-n L-PSOM, m = 3, inverse (3 inputs), batch {B}, best of {REPEATS}")
    first = None
    for n in (5, 7, 11, 15):
        model = LocalPSOM.from_function(target, [(-1.0, 1.0)] * 3, [n] * 3, subgrid=3)
        t, result = per_query_us(model, X)
        first = t if first is None else first
        print(f"n = {n:2d} ({n ** 3:5d} nodes): {t:7.2f} us/query (ratio to n = 5: "
              f"{t / first:.2f}, matched {np.mean(result.success):.1%})")


if __name__ == "__main__":
    main()
