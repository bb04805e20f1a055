"""Error-bar calibration of lattice and kernel PSOMs on smooth maps drawn at random.

For each family of tests/calibration_maps.py (sums of sines, of Gaussian bumps, random
polynomials; the planar arm and the Puma 560's position), m = 2..4 inputs and n = 3..5
nodes per axis, it prints the share of answers
whose true error lies within two sigma (the target: 90-98 %) and the median sigma over the
median true error (target: 0.5-3), forward (w(s) at random s) and inverse (the
parameters completed from given outputs of an invertible map), for the lattice PSOM's
truncation estimate (`PSOM.error`) and, with --kernel, the KernelPSOM's posterior
standard deviation on the same samples, and with --local a LocalPSOM's (n^m windows of an
(n + 3)^m lattice). docs/error-bars.md shows its output.

    python benchmarks/bench_calibration.py [--kernel] [--local] [--maps 4] [--points 400]

The lattice rows take about 10 s. --kernel is slow beyond m = 3 (each KernelPSOM chooses
its kernel by leave-one-out over several families and scales: minutes at 5^4 samples);
docs/error-bars.md uses --kernel --m 2 3 --maps 2 --points 300 (about 45 s).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from calibration_maps import (FAMILIES, KINEMATIC, kernel_model, lattice_model,  # noqa: E402
                              local_model, measure)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kernel", action="store_true", help="also the KernelPSOM")
    parser.add_argument("--local", action="store_true",
                        help="also a LocalPSOM: n^m windows of an (n + 3)^m lattice")
    parser.add_argument("--maps", type=int, default=4)
    parser.add_argument("--points", type=int, default=400)
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--m", type=int, nargs="*", default=[2, 3, 4])
    args = parser.parse_args()
    models = [("lattice", lattice_model)] + ([("kernel", kernel_model)] if args.kernel else []) \
        + ([("local", local_model)] if args.local else [])
    print("| model | family | m | n | forward within 2 sigma | forward median ratio "
          "| inverse within 2 sigma | inverse median ratio |")
    print("|---|---|---|---|---|---|---|---|")
    start = time.perf_counter()
    for name, model_of in models:
        # the random families at every m asked for; the kinematic maps (one fixed map
        # each, as tests/test_calibration.py measures them) at their own m
        cases = [(family, m, args.seed + 100 * m, args.maps, args.points)
                 for family in FAMILIES for m in args.m]
        cases += [(family, m, 7, 1, 3000) for family, (_, m) in KINEMATIC.items()
                  if m in args.m]
        for family, m, seed, maps, points in cases:
            for n in (3, 4, 5):
                cells = []
                for direction in ("forward", "inverse"):
                    r = measure(model_of, family, m, n, direction, seed + n, maps, points)
                    cells += [f"{100 * r['coverage']:.0f} %", f"{r['ratio']:.2f}"]
                print(f"| {name} | {family} | {m} | {n} | " + " | ".join(cells) + " |",
                      flush=True)
    print(f"\n({time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
