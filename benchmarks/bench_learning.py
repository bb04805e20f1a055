"""Speed of the learning rules, measured side by side (run: python benchmarks/bench_learning.py).

* ``adapt``: one call for a sequence of B examples versus the straightforward loop of
  ``model.complete`` plus a fresh weight installation per example (what a user would
  write with the public API alone). The naive loop re-derives the Eq. 8.3 metric from
  the changing weights at every step, adapt fixes it at the call, hence the small
  difference of the resulting weights.
* ``self_organize``: the batch map (one vectorised update per pass) versus the on-line
  Kohonen rule (one sample per update) on the same data.
"""

from __future__ import annotations

import time

import numpy as np

from psom import PSOM, self_organize
from psom.tasks.barrel import barrel, barrel_grid


def _naive_adapt(model: PSOM, X: np.ndarray, rate: float) -> None:
    for x in X:
        r = model.complete(x)
        _, h = model.basis_at(r.s)
        W = model.flat_weights + rate * np.outer(h, x - r.w)
        model.set_weights(W.reshape(model.weights.shape))


def _time(fn, repeat: int = 3) -> float:
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def main() -> None:
    rng = np.random.default_rng(0)
    W, nodes = barrel_grid((3, 3, 3))
    xin = rng.uniform(-1, 1, (400, 3))
    X = np.hstack([xin, barrel(xin) + 0.05 * rng.standard_normal((400, 3))])
    t_fast = _time(lambda: PSOM(W, nodes).adapt(X, rate=0.3))
    t_naive = _time(lambda: _naive_adapt(PSOM(W, nodes), X, 0.3))
    a, b = PSOM(W, nodes), PSOM(W, nodes)
    a.adapt(X, rate=0.3)
    _naive_adapt(b, X, 0.3)
    print(f"adapt, 3x3x3 barrel, {len(X)} steps: {1e3 * t_fast / len(X):.3f} ms/step; naive "
          f"complete+install loop {1e3 * t_naive / len(X):.3f} ms/step; ratio "
          f"{t_naive / t_fast:.2f}; max weight difference "
          f"{np.abs(a.weights - b.weights).max():.1e}")

    data = rng.uniform(-1, 1, (2000, 2))
    t_batch = _time(lambda: self_organize(data, (10, 10), method="batch", steps=60, random_state=0))
    t_online = _time(lambda: self_organize(data, (10, 10), method="online", steps=20000,
                                           random_state=0), repeat=1)
    qb = self_organize(data, (10, 10), method="batch", steps=60, random_state=0).quantization_error
    qo = self_organize(data, (10, 10), method="online", steps=20000,
                       random_state=0).quantization_error
    print(f"self_organize 10x10 on 2000 samples: batch (60 passes) {t_batch:.3f} s, QE {qb:.4f}; "
          f"online (20000 steps) {t_online:.3f} s, QE {qo:.4f}; ratio {t_online / t_batch:.1f}")


if __name__ == "__main__":
    main()
