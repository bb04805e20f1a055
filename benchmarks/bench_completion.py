"""Batched completion speed on the 6-DOF Puma 3^6 Chebyshev PSOM (issue 2, Performance).

Prints, measured side by side in one run:
- completions per second for a batch of 10,000 inverse-kinematics queries
  (9 input components: position, approach and normal vectors), mean LM iterations;
- the flop rate those completions achieve, as a fraction of this machine's float64 GEMM
  rate (2000 x 2000 matmul) measured in the same run;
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

    model.complete(X[:256])  # warm caches
    times = {1: [], 2: []}
    for _ in range(args.repeat):
        for workers in times:
            t = time.perf_counter()
            result = model.complete(X, workers=workers)
            times[workers].append(time.perf_counter() - t)
    best = min(times[1])
    rate = args.batch / best
    rate2 = args.batch / min(times[2])
    iters = result.iterations.mean()
    # one Jacobian evaluation per trial step and one at the start; at most one value-only
    # evaluation of the inputs for the final (unevaluated) step; all d components at the end
    evaluations = result.iterations.sum() + args.batch
    flops = (evaluations * flops_per_evaluation(model, inputs.size, 1)
             + args.batch * flops_per_evaluation(model, inputs.size, 0)
             + args.batch * flops_per_evaluation(model, model.d, 0))
    peak = gemm_rate()
    achieved = flops / best

    singles = []
    for b in range(200):
        t = time.perf_counter()
        model.complete(X[b])
        singles.append(time.perf_counter() - t)
    latency = float(np.median(singles))

    t = time.perf_counter()
    naive_s = np.array([naive_completion(model, X[b], P[b], inputs) for b in range(args.naive)])
    naive_rate = args.naive / (time.perf_counter() - t)
    agree = np.abs(naive_s - result.s[:args.naive]).max()

    err = problem.position_error(problem.angles(result.x), X)
    print(f"model: 3^6 Chebyshev Puma PSOM, d = {model.d}, {inputs.size} input components")
    print(f"batch {args.batch}: {rate:,.0f} completions/s with workers=1 (best of {args.repeat}: "
          f"{', '.join(f'{t:.3f}' for t in times[1])} s)")
    print(f"  workers=2: {rate2:,.0f} completions/s ({rate2 / rate:.2f}x)")
    print(f"  mean LM iterations {iters:.2f}, converged {result.converged.mean():.2%}, "
          f"mean position error {err.mean():.1f} mm")
    print(f"  {flops / args.batch / 1e6:.3f} MFLOP per completion, {achieved / 1e9:.1f} GFLOP/s")
    print(f"float64 GEMM 2000x2000: {peak / 1e9:.1f} GFLOP/s -> ratio {achieved / peak:.1%} "
          f"(workers=2: {achieved * rate2 / rate / peak:.1%})")
    print(f"naive per-query least_squares: {naive_rate:,.0f} completions/s "
          f"-> speed-up {rate / naive_rate:,.0f}x, workers=2 {rate2 / naive_rate:,.0f}x "
          f"(max |s difference| {agree:.1e})")
    print(f"single-query latency (median of 200): {latency * 1e3:.2f} ms")


if __name__ == "__main__":
    main()
