"""Throughput of psom.dask.complete on a LocalCluster with 1 and 2 worker processes.

Task: inverse kinematics of the 3-DOF Puma 560 (wrist at zero) with a 3x3x3 Chebyshev
PSOM, targets drawn uniformly in joint space. Each configuration is timed side by side
on the same queries, after a warm-up pass that starts the workers and ships the model.

    python benchmarks/bench_dask.py [n_queries] [chunk]
"""

from __future__ import annotations

import sys
import time

import numpy as np


def main() -> None:
    import dask.array as da
    import distributed

    import psom.dask
    from psom import PSOM
    from psom.kinematics import puma560

    n = int(sys.argv[1]) if len(sys.argv) > 1 else 40_000
    chunk = int(sys.argv[2]) if len(sys.argv) > 2 else 2_500
    arm = puma560("fgl")
    ranges = np.radians([(-135, -45), (-180, -100), (-35, 55)])

    def position(q):
        return arm.position(np.c_[q, np.zeros((len(q), 3))])

    model = PSOM.from_function(position, ranges, (3, 3, 3), spacing="chebyshev")
    rng = np.random.default_rng(0)
    q = rng.uniform(ranges[:, 0], ranges[:, 1], (n, 3))
    X = np.c_[np.full((n, 3), np.nan), position(q)]
    Xd = da.from_array(X, chunks=(chunk, 6))

    t = time.perf_counter()
    ref = model.complete(X)
    rates = {"in-process, workers=1": n / (time.perf_counter() - t)}
    for workers in (1, 2):
        with distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                      host="127.0.0.1", dashboard_address=None) as cluster, \
                distributed.Client(cluster) as client:
            warm = psom.dask.complete(model, Xd[: chunk * workers])
            client.compute(warm.x, sync=True)
            lazy = psom.dask.complete(model, Xd)
            t = time.perf_counter()
            x, conv = client.compute([lazy.x, lazy.converged], sync=True)
            rates[f"dask, {workers} worker process(es)"] = n / (time.perf_counter() - t)
        assert x.tobytes() == ref.x.tobytes() and np.array_equal(conv, ref.converged)
    print(f"{n} inverse-kinematics completions, chunks of {chunk}, "
          f"{np.mean(ref.converged):.1%} converged; results bit-equal to in-process")
    base = rates["dask, 1 worker process(es)"]
    for name, rate in rates.items():
        print(f"  {name:34s} {rate:10.0f} completions/s   x{rate / base:.2f} vs 1 worker")


if __name__ == "__main__":
    main()
