"""One-shot adaptation cost versus the number of omega components (Sect. 9.2.2).

The Meta-PSOM search runs on the context components only and evaluates omega once at
s*, so completing hundreds of omega components should cost little more than the
search itself. Prints the time of MetaPSOM.predict for a 3x3 Meta-PSOM with a 2-D
context and growing omega, relative to omega of size 1, for single observations
(call overhead) and batches of 1000.

    python benchmarks/bench_meta.py
"""

from __future__ import annotations

import time

import numpy as np

from psom._meta import MetaPSOM


def _best(f, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    rng = np.random.default_rng(0)
    grid = np.stack(np.meshgrid(np.linspace(0, 1, 3), np.linspace(0, 1, 3), indexing="ij"), -1)
    contexts = np.stack([np.sin(grid[..., 0]) + grid[..., 1], grid[..., 0] * np.cos(grid[..., 1])],
                        -1)
    queries = rng.uniform(0.1, 0.9, (1000, 2))
    queries = np.stack([np.sin(queries[:, 0]) + queries[:, 1],
                        queries[:, 0] * np.cos(queries[:, 1])], -1)
    base = {}
    print(f"{'n_omega':>8} {'single [ms]':>12} {'ratio':>6} {'batch 1000 [ms]':>16} {'ratio':>6}")
    for p in (1, 18, 100, 500, 2000):
        omegas = rng.normal(size=(3, 3, p))
        meta = MetaPSOM.invest(contexts, omegas)
        meta.predict(queries[0])
        t1 = _best(lambda m=meta: m.predict(queries[0]), 50)
        tb = _best(lambda m=meta: m.predict(queries), 5)
        base.setdefault("1", t1)
        base.setdefault("b", tb)
        print(f"{p:8d} {1e3 * t1:12.3f} {t1 / base['1']:6.2f} {1e3 * tb:16.2f} "
              f"{tb / base['b']:6.2f}")


if __name__ == "__main__":
    main()
