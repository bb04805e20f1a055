"""Inverse speed of a kernel manifold against the lattice PSOM of the same samples (issue 21).

The 6-DOF Puma pose task (`psom.tasks.puma.inverse_6dof_problem`, 3^6 = 729 equidistant
joint samples, 9 pose components given, the 6 joints completed): the lattice PSOM of those
samples and a `psom.KernelPSOM` fitted to the very same samples, side by side in one run:

- single queries through a prepared ``model.mapping`` (median over queries, wall clock);
- a batch of queries through the mapping (``full_output=True``: one compiled call), on one
  thread and on every core (us per query);
- single queries through ``model.complete`` (the kernel's answers carry error bars: the
  Gaussian-process variance at s* and its propagation through the implicit function);
- mean LM iterations, the share MATCHED and the position error after the true forward
  kinematics (the accuracy the speed is bought with).

``--map smooth6`` runs the same comparison on an ill-conditioned inverse instead: the smooth
6-input map of ``benchmarks/bench_accuracy.py`` (3^6 = 729 samples, its 6 outputs given, the
6 inputs completed; three outputs are symmetric in the inputs, so the Jacobian is near
rank-deficient and the search crawls along curved valleys), error against the true map.
Both print the kernel search's iteration histogram.

Timings on a shared machine are noisy: compare the ratios of one run, run it 2-3 times.
Run: ``python benchmarks/bench_kernel.py [--map puma|smooth6] [--queries 300] [--batch 3000]
[--family gaussian]`` (``--family`` restricts the kernel's choice of family, the fit's bulk:
the default tries all of them, about a minute on a quiet 2-core machine; these tasks'
choice is gaussian).
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

import psom
from psom.tasks.puma import inverse_6dof_problem

from bench_accuracy import SMOOTH6  # the accuracy benchmark's inverse map
from bench_completion import median_latency  # the same single-query timing


class Smooth6:
    """bench_accuracy's smooth 6-input map as an inverse task (the problem interface used
    below): outputs y0..y5 given, inputs q0..q5 completed."""

    feature_names = [f"y{i}" for i in range(6)]
    angle_names = [f"q{i}" for i in range(6)]

    def sample_angles(self, count: int, rng: np.random.Generator) -> np.ndarray:
        return rng.uniform(0.2, 0.8, size=(count, 6))

    def queries(self, q: np.ndarray) -> np.ndarray:
        return np.column_stack([np.full((q.shape[0], 6), np.nan), SMOOTH6(q)])

    def angles(self, x: np.ndarray) -> np.ndarray:
        return x[:, :6]

    def position_error(self, q: np.ndarray, Q: np.ndarray) -> np.ndarray:
        """Largest error of the true map at the answer, in outputs' spans (not mm)."""
        span = np.ptp(SMOOTH6(np.random.default_rng(0).uniform(0, 1, (4096, 6))), axis=0)
        return np.max(np.abs(SMOOTH6(q) - Q[:, 6:]) / span, axis=1)


def task(name: str) -> tuple[psom.PSOM, object, str]:
    if name == "puma":
        lattice, problem = inverse_6dof_problem(3, "equidistant")
        return lattice, problem, "mm"
    names = [f"q{i}" for i in range(6)] + [f"y{i}" for i in range(6)]
    lattice = psom.PSOM.from_function(SMOOTH6, [(0.0, 1.0)] * 6, [3] * 6, names=names)
    return lattice, Smooth6(), "of the span"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--queries", type=int, default=300, help="single queries timed")
    parser.add_argument("--batch", type=int, default=3000)
    parser.add_argument("--family", default=None, help="the kernel family (default: chosen)")
    parser.add_argument("--map", default="puma", choices=("puma", "smooth6"))
    args = parser.parse_args()
    warnings.simplefilter("ignore")  # status warnings of single unmatched queries

    lattice, problem, unit = task(args.map)
    S = lattice.node_points().reshape(-1, lattice.m)
    X = lattice.weights.reshape(-1, lattice.d)
    t = time.perf_counter()
    kernel = psom.KernelPSOM(S, X, names=lattice.names, family=args.family)
    fit = time.perf_counter() - t
    c = kernel.choice
    print(f"{args.map} 3^6 task: {S.shape[0]} samples, {len(problem.feature_names)} of "
          f"{lattice.d} components given; KernelPSOM fitted in {fit:.1f} s ({c.family}, "
          f"leave-one-out {c.score:.2g})")
    rng = np.random.default_rng(0)
    q = problem.sample_angles(max(args.queries, args.batch), rng)
    Q = problem.queries(q)
    inputs = np.flatnonzero(~np.isnan(Q[0]))
    V = np.ascontiguousarray(Q[:, inputs])
    B = np.ascontiguousarray(V[:args.batch])
    rows = {}
    for label, model in (("lattice", lattice), ("kernel", kernel)):
        ik = model.mapping(problem.feature_names, problem.angle_names)
        ik(V[0])
        single = median_latency(lambda b, f=ik: f(V[b]), args.queries)
        one = model.mapping(problem.feature_names, problem.angle_names, workers=1)
        one(B[:8])
        # full_output: one compiled call (without it, a batch with unmatched queries is run
        # again for the report)
        t = time.perf_counter()
        one(B, full_output=True)
        batch1 = (time.perf_counter() - t) / B.shape[0]
        t = time.perf_counter()
        ik(B, full_output=True)
        batch = (time.perf_counter() - t) / B.shape[0]
        model.complete(Q[0])
        complete = median_latency(lambda b, m=model: m.complete(Q[b]), min(args.queries, 100))
        r = model.complete(Q[:args.batch], workers=1)
        err = problem.position_error(problem.angles(r.x), Q[:args.batch])
        rows[label] = (single, batch1, batch, complete)
        ok = r.status == psom.Status.MATCHED
        unconverged = np.mean(r.status == psom.Status.NOT_CONVERGED)
        print(f"  {label:8s} mapping single {1e6 * single:7.1f} us | batch {1e6 * batch1:6.1f} "
              f"us/query (1 thread), {1e6 * batch:6.1f} (all cores) | complete single "
              f"{1e6 * complete:7.1f} us | iterations {r.iterations.mean():.2f}, matched "
              f"{np.mean(ok):.1%}, not converged {unconverged:.1%}"
              f" | error of the matched: median {np.median(err[ok]):.3g}, 99 % "
              f"{np.percentile(err[ok], 99):.3g}, max {err[ok].max():.3g} {unit}")
        top = int(r.iterations.max()) + 1
        edges = [e for e in (0, 3, 5, 8, 12, 20, 30, 50) if e < top] + [top]
        counts = np.histogram(r.iterations, bins=edges)[0]
        print("           iterations " + ", ".join(
            f"{lo}-{hi - 1}: {c}" for lo, hi, c in zip(edges[:-1], edges[1:], counts)))
    ratio = [a / b for a, b in zip(rows["kernel"], rows["lattice"])]
    print(f"  kernel / lattice: single {ratio[0]:.2f}x, batch {ratio[1]:.2f}x (1 thread), "
          f"{ratio[2]:.2f}x (all cores), complete {ratio[3]:.2f}x")


if __name__ == "__main__":
    main()
