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

Timings on a shared machine are noisy: compare the ratios of one run, run it 2-3 times.
Run: ``python benchmarks/bench_kernel.py [--queries 300] [--batch 3000] [--family gaussian]``
(``--family`` restricts the kernel's choice of family, the fit's bulk: the default tries all
of them, about a minute on a quiet 2-core machine; this task's choice is gaussian).
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

import psom
from psom.tasks.puma import inverse_6dof_problem

from bench_completion import median_latency  # the same single-query timing


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--queries", type=int, default=300, help="single queries timed")
    parser.add_argument("--batch", type=int, default=3000)
    parser.add_argument("--family", default=None, help="the kernel family (default: chosen)")
    args = parser.parse_args()
    warnings.simplefilter("ignore")  # status warnings of single unmatched queries

    lattice, problem = inverse_6dof_problem(3, "equidistant")
    S = lattice.node_points().reshape(-1, lattice.m)
    X = lattice.weights.reshape(-1, lattice.d)
    t = time.perf_counter()
    kernel = psom.KernelPSOM(S, X, names=lattice.names, family=args.family)
    fit = time.perf_counter() - t
    c = kernel.choice
    print(f"Puma 3^6 pose task: {S.shape[0]} samples, {len(problem.feature_names)} of "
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
        print(f"  {label:8s} mapping single {1e6 * single:7.1f} us | batch {1e6 * batch1:6.1f} "
              f"us/query (1 thread), {1e6 * batch:6.1f} (all cores) | complete single "
              f"{1e6 * complete:7.1f} us | iterations {r.iterations.mean():.2f}, matched "
              f"{np.mean(r.success):.1%}, position error median {np.median(err):.2f} mm, "
              f"99 % {np.percentile(err, 99):.1f} mm")
    ratio = [a / b for a, b in zip(rows["kernel"], rows["lattice"])]
    print(f"  kernel / lattice: single {ratio[0]:.2f}x, batch {ratio[1]:.2f}x (1 thread), "
          f"{ratio[2]:.2f}x (all cores), complete {ratio[3]:.2f}x")


if __name__ == "__main__":
    main()
