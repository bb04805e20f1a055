"""Design families for the lattice error-bar estimator (psom._error_bars).

The estimator's choices were made on THESE maps only, never on tests/calibration_maps.py's
families (sines, Gaussian bumps, random polynomials, the planar arm, the Puma 560): exp of
random quadratic forms, rational (Runge-type) bumps, tanh ridges, log-cosh ridges, and the
spherical-to-Cartesian map (a trigonometric map, as kinematic chains are). It prints the
same coverage / median-ratio summary as benchmarks/bench_calibration.py, pooled per family.

    python benchmarks/design_calibration.py [--maps 4] [--points 400]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import calibration_maps as cm  # noqa: E402


def exp_quadratic(rng, m, k):
    """exp of a random quadratic form (plus linear term) in s - 0.5."""
    A = rng.normal(0, 1.2, (k, m, m))
    b = rng.normal(0, 1.0, (k, m))
    return lambda s: np.exp(np.einsum("bm,kmn,bn->bk", s - 0.5, A, s - 0.5) / m
                            + (s - 0.5) @ b.T)


def rational(rng, m, k):
    """1 / (1 + |A (s - c)|^2): Runge-type bumps with poles off the real box."""
    A = rng.normal(0, 1.5, (k, m, m))
    c = rng.uniform(0, 1, (k, m))
    return lambda s: 1.0 / (1.0 + (np.einsum("kmn,bkn->bkm", A, s[:, None, :] - c[None]) ** 2)
                            .sum(-1))


def tanh_ridge(rng, m, k):
    """tanh of random linear forms, summed over two ridges."""
    w = rng.normal(0, 1.5, (k, 2, m))
    b = rng.normal(0, 0.5, (k, 2))
    return lambda s: np.tanh(np.einsum("kim,bm->bki", w, s - 0.5) + b).sum(-1)


def logcosh(rng, m, k):
    """log cosh of random linear forms plus a random product term."""
    w = rng.normal(0, 2.0, (k, m))
    c = rng.normal(0, 0.5, k)
    return lambda s: np.log(np.cosh((s - 0.5) @ w.T)) + c * np.prod(s, axis=1)[:, None]


def spherical(rng, m, k):
    """(r, azimuth, elevation) -> Cartesian, over a random box of angles (m = 3); for
    m = 2 the polar map; for m = 4 a 4-D hyperspherical one. Unique inverse."""
    lo = rng.uniform(0.0, 0.5, m)
    span = rng.uniform(0.6, 1.2, m)

    def f(s):
        q = lo + span * s
        r = 1.0 + q[:, 0]
        out, sinprod = [], np.ones(s.shape[0])
        for v in range(1, m):
            out.append(r * sinprod * np.cos(q[:, v]))
            sinprod = sinprod * np.sin(q[:, v])
        out.append(r * sinprod)
        return np.stack(out, axis=1)
    return f


DESIGN = {"exp_quadratic": exp_quadratic, "rational": rational, "tanh_ridge": tanh_ridge,
          "logcosh": logcosh}


def run(maps: int = 4, points: int = 400, ms=(2, 3, 4), ns=(3, 4, 5), verbose=False):
    rows = {}
    saved = dict(cm.FAMILIES), dict(cm.KINEMATIC)
    cm.FAMILIES.clear()
    cm.FAMILIES.update(DESIGN)
    try:
        for family in list(DESIGN) + ["spherical"]:
            for direction in ("forward", "inverse"):
                parts = []
                for m in ms:
                    for n in ns:
                        if family == "spherical":
                            cm.KINEMATIC.clear()
                            cm.KINEMATIC["spherical"] = (spherical, m)
                            p = cm.measure(cm.lattice_model, family, m, n, direction,
                                           99 + 10 * m + n, maps=2, points=points)
                        else:
                            p = cm.measure(cm.lattice_model, family, m, n, direction,
                                           31 + 100 * m + n, maps=maps, points=points)
                        if verbose:
                            print(f"  {family} {direction} m={m} n={n}: "
                                  f"{100 * p['coverage']:.0f} % {p['ratio']:.2f}")
                        parts.append(p)
                rows[family, direction] = cm.summary(np.concatenate([p["err"] for p in parts]),
                                                     np.concatenate([p["sigma"] for p in parts]))
    finally:
        cm.FAMILIES.clear()
        cm.FAMILIES.update(saved[0])
        cm.KINEMATIC.clear()
        cm.KINEMATIC.update(saved[1])
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maps", type=int, default=4)
    parser.add_argument("--points", type=int, default=400)
    parser.add_argument("-v", action="store_true")
    args = parser.parse_args()
    rows = run(args.maps, args.points, verbose=args.v)
    print("| design map | forward within 2 sigma | forward median ratio | inverse within 2 sigma "
          "| inverse median ratio |")
    print("|---|---|---|---|---|")
    for family in list(DESIGN) + ["spherical"]:
        f, i = rows[family, "forward"], rows[family, "inverse"]
        print(f"| {family} | {100 * f['coverage']:.1f} % | {f['ratio']:.2f} | "
              f"{100 * i['coverage']:.1f} % | {i['ratio']:.2f} |")


if __name__ == "__main__":
    main()
