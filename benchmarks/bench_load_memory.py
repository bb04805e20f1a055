"""Peak memory of psom.load against the size of the model file (traced with tracemalloc).

Loading reads each member straight into its array and the model keeps one copy, so the
peak should stay near twice the file size; reading the whole file first, as psom did
before format version 2, needs about four times. The model is a random PSOM of about
``size_mb`` megabytes (default 200).

    python benchmarks/bench_load_memory.py [size_mb] [repeats]
"""

from __future__ import annotations

import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np


def main() -> None:
    import psom

    size_mb = float(sys.argv[1]) if len(sys.argv) > 1 else 200.0
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    d = 64
    n = int(round(np.sqrt(size_mb * 1e6 / 8 / d)))
    model = psom.PSOM(np.random.default_rng(0).normal(size=(n, n, d)))
    with tempfile.TemporaryDirectory() as tmp:
        path = model.save(Path(tmp) / "model.npz")
        size = path.stat().st_size
        del model
        print(f"model file: {size / 1e6:.1f} MB (lattice {n} x {n}, d = {d})")
        for run in range(repeats):
            tracemalloc.start()
            start = time.perf_counter()
            loaded = psom.load(path)
            seconds = time.perf_counter() - start
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
            del loaded
            print(f"run {run + 1}: peak {peak / 1e6:.1f} MB = {peak / size:.3f} x the file, "
                  f"{seconds:.2f} s")


if __name__ == "__main__":
    main()
