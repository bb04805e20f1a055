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

import numpy as np  # noqa: E402
from calibration_maps import (FAMILIES, KINEMATIC, kernel_model, lattice_model,  # noqa: E402
                              local_model, measure, summary)


def speed(batch: int = 2000, repeats: int = 9) -> None:
    """Wall times (the fastest of a few runs): a batch completion, reading its
    Completion.error, model.error at the same points, and building the tables once (a
    lattice, a Local-PSOM's windows)."""
    import psom
    from psom import _error_bars

    def best(f):  # the fastest of a few runs (the machine is shared: the least disturbed)
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            f()
            times.append(time.perf_counter() - t0)
        return min(times)

    f = KINEMATIC["puma_position"][0](np.random.default_rng(0), 3, 3)
    rng = np.random.default_rng(1)
    s = rng.uniform(0.05, 0.95, (batch, 3))
    X = np.concatenate([np.full((batch, 3), np.nan), f(s)], axis=1)
    print("| model | batch completion (us/query) | + Completion.error (us/query) "
          "| + the NumPy path's (us/query) | model.error (us/point) | tables (ms) |\n"
          "|---|---|---|---|---|---|")
    for name, model in [
            ("PSOM 5^3 (Puma position)", lattice_model(f, 3, 5)),
            ("LocalPSOM 10^3, 4^3 windows", psom.LocalPSOM.from_function(
                f, [(0.0, 1.0)] * 3, [10] * 3, subgrid=4))]:
        model.complete(X)
        complete = best(lambda: model.complete(X))
        error = best(lambda: model.complete(X).error) - complete
        # the same error bars through the NumPy evaluator's Jacobian and the NumPy
        # propagation (the path before the compiled one; the test's reference), side by side
        P = np.where(np.isnan(X), 0.0, model.metric_weights)

        def numpy_path():
            r = model.complete(X)
            J = model._evaluator(np.arange(model.d)).value_and_jacobian(r.s)[1]
            return _error_bars.propagate(model._error(r.s, np.arange(model.d)), J, P)

        reference = best(numpy_path) - complete
        forward = best(lambda: model.error(s))
        if isinstance(model, psom.LocalPSOM):
            def build():
                _error_bars.window_table(model.nodes, model.weights, model.subgrid,
                                         model.parameter_components)
        else:
            def build():
                _error_bars.truncation_table(model.nodes, model.weights,
                                             model.parameter_components)
        print(f"| {name} | {1e6 * complete / batch:.1f} | {1e6 * error / batch:.1f} "
              f"| {1e6 * reference / batch:.1f} "
              f"| {1e6 * forward / batch:.1f} | {1e3 * best(build):.1f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kernel", action="store_true", help="also the KernelPSOM")
    parser.add_argument("--local", action="store_true",
                        help="also a LocalPSOM: n^m windows of an (n + 3)^m lattice")
    parser.add_argument("--maps", type=int, default=4)
    parser.add_argument("--points", type=int, default=400)
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--m", type=int, nargs="*", default=[2, 3, 4])
    parser.add_argument("--speed", action="store_true",
                        help="only what the error bars cost: per query in a batch, and the "
                             "tables (lattice and Local-PSOM)")
    args = parser.parse_args()
    if args.speed:
        return speed()
    models = [("lattice", lattice_model)] + ([("kernel", kernel_model)] if args.kernel else []) \
        + ([("local", local_model)] if args.local else [])
    print("| model | family | m | n | forward within 2 sigma | forward median ratio "
          "| inverse within 2 sigma | inverse median ratio |")
    print("|---|---|---|---|---|---|---|---|")
    start = time.perf_counter()
    pooled: dict[tuple[str, str, str], list[dict]] = {}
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
                    pooled.setdefault((name, family, direction), []).append(r)
                print(f"| {name} | {family} | {m} | {n} | " + " | ".join(cells) + " |",
                      flush=True)
    # pooled over m and n, as tests/test_calibration.py pools them (with the defaults)
    print("\n| model | map | forward within 2 sigma | forward median ratio "
          "| inverse within 2 sigma | inverse median ratio |")
    print("|---|---|---|---|---|---|")
    for name, _ in models:
        for family in list(FAMILIES) + [f for f, (_, m) in KINEMATIC.items() if m in args.m]:
            cells = []
            for direction in ("forward", "inverse"):
                parts = pooled[name, family, direction]
                r = summary(np.concatenate([p["err"] for p in parts]),
                            np.concatenate([p["sigma"] for p in parts]))
                cells += [f"{100 * r['coverage']:.1f} %", f"{r['ratio']:.2f}"]
            print(f"| {name} | {family} | " + " | ".join(cells) + " |")
    print(f"\n({time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
