"""Batched completion speed on the 6-DOF Puma 3^6 Chebyshev PSOM (issue 2, Performance).

Prints, measured side by side in one run, for the NumPy engine and (when numba is
installed) the compiled engine:
- completions per second for a batch of 10,000 inverse-kinematics queries
  (9 input components: position, approach and normal vectors), mean LM iterations;
- the flop rate those completions achieve, as a fraction of this machine's float64 GEMM
  rate (2000 x 2000 matmul, all cores) measured in the same run;
- the speed-up over a naive per-query ``scipy.optimize.least_squares`` completion on the
  same PSOM (same residuals, same Jacobian from the model);
- the single-query latency.

Run: ``python benchmarks/bench_completion.py [--batch 10000] [--repeat 3]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.optimize import least_squares

from psom.tasks.puma import inverse_6dof_problem


def gemm_rate(n: int = 2000, repeat: int = 3) -> float:
    a = np.random.default_rng(0).random((n, n))
    a @ a
    best = min(_timed(lambda: a @ a) for _ in range(repeat))
    return 2.0 * n**3 / best


def _timed(f) -> float:
    t = time.perf_counter()
    f()
    return time.perf_counter() - t


def flops_per_evaluation(model, columns: int, order: int) -> float:
    """Multiply-adds x 2 of the two-group contraction for one query (see psom.evaluation)."""
    ev = model._evaluator(np.arange(columns))
    p = len(ev.g1.axes)
    c1 = 1 + p if order else 1
    c2 = 1 + (model.m - p) if order else 1
    n1, n2 = ev.g1.size, ev.g2.size
    return 2.0 * c2 * n2 * columns * n1 + 2.0 * c2 * columns * n1 * c1


def flops_needed(model, result, inputs: int) -> float:
    """Flops the search needs: value and Jacobian of the inputs at the start and at every
    trial step, and w(s*) in all d components once (whichever engine, however computed)."""
    jacobians = result.iterations.sum() + len(result)
    return (jacobians * flops_per_evaluation(model, inputs, 1)
            + len(result) * flops_per_evaluation(model, model.d, 0))


def naive_completion(model, x, p, inputs):
    """Per-query scipy least_squares from the same start node: the baseline."""
    root = np.sqrt(p[inputs])
    from psom.search import start_points
    s0 = start_points(model._flat[:, inputs], x[None, inputs], p[None, inputs], model.nodes)[0]

    def residual(s):
        return root * (model(s, components=inputs) - x[inputs])

    def jac(s):
        return root[:, None] * model.jacobian(s, components=inputs)

    return least_squares(residual, s0, jac=jac, method="lm", xtol=1e-6).x


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=10_000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--naive", type=int, default=200, help="queries for the naive baseline")
    args = parser.parse_args()

    model, problem = inverse_6dof_problem(3, "chebyshev")
    rng = np.random.default_rng(0)
    q = problem.sample_angles(args.batch, rng)
    X = problem.queries(q)
    P = np.where(np.isnan(X), 0.0, model.metric_weights)
    inputs = np.flatnonzero(P[0] > 0)

    try:
        import numba  # noqa: F401

        engines = ["numpy", "compiled"]
    except ImportError:
        engines = ["numpy"]
    runs = [(engine, workers) for engine in engines for workers in (1, 2)]
    times: dict = {run: [] for run in runs}
    results = {}
    for engine in engines:
        model.complete(X, engine=engine)  # warm caches (and the compiled kernels)
    for _ in range(args.repeat):
        for engine, workers in runs:
            t = time.perf_counter()
            results[engine] = model.complete(X, engine=engine, workers=workers)
            times[engine, workers].append(time.perf_counter() - t)
    peak = gemm_rate()

    latency = {}
    for engine in engines:
        singles = []
        for b in range(200):
            t = time.perf_counter()
            model.complete(X[b], engine=engine)
            singles.append(time.perf_counter() - t)
        latency[engine] = float(np.median(singles))

    t = time.perf_counter()
    naive_s = np.array([naive_completion(model, X[b], P[b], inputs) for b in range(args.naive)])
    naive_rate = args.naive / (time.perf_counter() - t)

    print(f"model: 3^6 Chebyshev Puma PSOM, d = {model.d}, {inputs.size} input components, "
          f"batch {args.batch}, best of {args.repeat}")
    print(f"float64 GEMM 2000x2000: {peak / 1e9:.1f} GFLOP/s; naive per-query least_squares: "
          f"{naive_rate:,.0f} completions/s")
    for engine in engines:
        result = results[engine]
        err = problem.position_error(problem.angles(result.x), X)
        flops = flops_needed(model, result, inputs.size)
        agree = np.abs(naive_s - result.s[:args.naive]).max()
        print(f"{engine} engine: mean LM iterations {result.iterations.mean():.2f}, converged "
              f"{result.converged.mean():.2%}, mean position error {err.mean():.1f} mm, "
              f"{flops / args.batch / 1e6:.3f} MFLOP per completion, "
              f"max |s - s_naive| {agree:.1e}")
        for workers in (1, 2):
            best = min(times[engine, workers])
            rate = args.batch / best
            print(f"  workers={workers}: {rate:,.0f} completions/s "
                  f"({', '.join(f'{t:.3f}' for t in times[engine, workers])} s), "
                  f"{flops / best / 1e9:.1f} GFLOP/s = {flops / best / peak:.1%} of GEMM, "
                  f"{rate / naive_rate:,.0f}x naive")
        print(f"  single-query latency (median of 200): {latency[engine] * 1e3:.3f} ms")
    if len(engines) == 2:
        ratio = min(times["numpy", 1]) / min(times["compiled", 1])
        print(f"compiled / numpy engine, workers=1: {ratio:.2f}x")


if __name__ == "__main__":
    main()
