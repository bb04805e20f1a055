"""Smooth maps drawn at random, and the error-bar calibration measured on them.

Shared by tests/test_calibration.py and benchmarks/bench_calibration.py. None of the
error-bar estimators' choices was made on these maps: the seeds below were fixed before
the first measurement on them and are not searched.

A family draws maps f: [0, 1]^m -> R^k; ``measure`` fits a model to f on a lattice and
compares its error bars with the true errors at random points, forward (w(s) against
f(s)) and inverse (the parameters completed from given f(s) against the true s, for maps
drawn near the identity so that the inverse is unique).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

import psom

Map = Callable[[np.ndarray], np.ndarray]


def sines(rng: np.random.Generator, m: int, k: int) -> Map:
    """Sums of three sines of random frequency (up to ~2 periods over the box) and phase."""
    w = rng.normal(0.0, 2.5, (k, 3, m))
    phase = rng.uniform(0, 2 * np.pi, (k, 3))
    amp = rng.normal(0.0, 1.0, (k, 3))
    return lambda s: np.einsum("ki,bki->bk", amp, np.sin(np.einsum("kim,bm->bki", w, s) + phase))


def gaussians(rng: np.random.Generator, m: int, k: int) -> Map:
    """Sums of three Gaussian bumps of random centre (in or near the box) and width."""
    c = rng.uniform(-0.2, 1.2, (k, 3, m))
    width = rng.uniform(0.35, 0.8, (k, 3))
    amp = rng.normal(0.0, 1.0, (k, 3))
    return lambda s: np.einsum("ki,bki->bk", amp, np.exp(
        -((s[:, None, None, :] - c[None]) ** 2).sum(-1) / (2 * width[None] ** 2)))


def polynomials(rng: np.random.Generator, m: int, k: int) -> Map:
    """Random polynomials of total degree 6 in s - 0.5, coefficients shrinking with degree."""
    exps = np.array([e for e in np.ndindex(*(7,) * m) if sum(e) <= 6])
    coef = rng.normal(0.0, 1.0, (len(exps), k)) / 2.0 ** exps.sum(1)[:, None]
    return lambda s: np.prod(((s[:, None, :] - 0.5) * 2.0) ** exps[None], axis=-1) @ coef


FAMILIES: dict[str, Callable[[np.random.Generator, int, int], Map]] = {
    "sines": sines, "gaussians": gaussians, "polynomials": polynomials}


def planar_arm(rng: np.random.Generator, m: int, k: int) -> Map:
    """The two-link planar arm (links 1 and 0.8), q in [0, 1.2] x [0.3, 1.5] (elbow bent
    one way: the inverse is unique), s in [0, 1]^2 scaled to that box; ``rng``, ``m`` and
    ``k`` unused (a fixed map)."""
    lo, span = np.array([0.0, 0.3]), np.array([1.2, 1.2])

    def f(s: np.ndarray) -> np.ndarray:
        q = lo + span * s
        a, b = q[:, 0], q[:, 0] + q[:, 1]
        return np.c_[np.cos(a) + 0.8 * np.cos(b), np.sin(a) + 0.8 * np.sin(b)]

    return f


def puma_position(rng: np.random.Generator, m: int, k: int) -> Map:
    """The Puma 560's wrist-centre position over its first three joints, each within the
    book's ranges (`psom.kinematics.PUMA_BOOK_RANGES_DEG`), the wrist joints at 0;
    s in [0, 1]^3 scaled to the ranges; ``rng``, ``m`` and ``k`` unused (a fixed map)."""
    from psom.kinematics import PUMA_BOOK_RANGES_DEG, puma560

    ranges = np.deg2rad(PUMA_BOOK_RANGES_DEG[:3])
    chain = puma560()

    def f(s: np.ndarray) -> np.ndarray:
        q = np.zeros((s.shape[0], 6))
        q[:, :3] = ranges[:, 0] + (ranges[:, 1] - ranges[:, 0]) * s
        return chain.position(q)

    return f


#: Fixed kinematic maps: name -> (map maker, m); their inverse is the map's own.
KINEMATIC: dict[str, tuple[Callable[[np.random.Generator, int, int], Map], int]] = {
    "planar_arm": (planar_arm, 2), "puma_position": (puma_position, 3)}


def near_identity(family: Callable[[np.random.Generator, int, int], Map],
                  rng: np.random.Generator, m: int) -> Map:
    """s + 0.15 g(s) / max |dg/ds| (sampled): an invertible map of the box with ``family``'s
    shape of nonlinearity (its Jacobian stays within 0.85-1.15 of the identity's)."""
    g = family(rng, m, m)
    probe = rng.uniform(0, 1, (400, m))
    h = 1e-5
    slopes = [np.abs(g(probe + h * np.eye(m)[v]) - g(probe)).max() / h for v in range(m)]
    scale = 0.15 / (m * max(max(slopes), 1e-12))
    return lambda s: s + scale * g(s)


def measure(model_of: Callable[[Map, int, int], psom.PSOM], family: str, m: int, n: int,
            direction: str, seed: int, maps: int = 4, points: int = 400) -> dict:
    """Coverage (share of |true error| <= 2 sigma) and median sigma / median |true error|,
    pooled over ``maps`` maps of ``family`` on an n^m lattice (``model_of(f, m, n)``)."""
    rng = np.random.default_rng(seed)
    errs, sigmas = [], []
    for _ in range(maps):
        if family in KINEMATIC:
            f = KINEMATIC[family][0](rng, m, m)
        elif direction == "forward":
            f = FAMILIES[family](rng, m, 2)
        else:
            f = near_identity(FAMILIES[family], rng, m)
        model = model_of(f, m, n)
        s = rng.uniform(0, 1, (points, m))
        if direction == "forward":
            err = model(s)[:, m:] - f(s)
            sig = model.error(s)[:, m:]
        else:
            x = np.concatenate([np.full((points, m), np.nan), f(s)], axis=1)
            r = model.complete(x)
            keep = r.status == psom.Status.MATCHED
            err = (r.x[:, :m] - s)[keep]
            sig = r.error[:, :m][keep]
        ok = np.isfinite(err) & np.isfinite(sig)
        errs.append(np.abs(err[ok]))
        sigmas.append(sig[ok])
    return summary(np.concatenate(errs), np.concatenate(sigmas))


def summary(err: np.ndarray, sigma: np.ndarray) -> dict:
    """Coverage and median ratio of pooled |true errors| and sigmas (finite ones)."""
    return {"coverage": float(np.mean(err <= 2 * sigma)),
            "ratio": float(np.median(sigma) / np.median(err)), "answers": int(err.size),
            "err": err, "sigma": sigma}


def lattice_model(f: Map, m: int, n: int, spacing: str = "equidistant") -> psom.PSOM:
    """A lattice PSOM of f on [0, 1]^m with n nodes per axis."""
    return psom.PSOM.from_function(f, [(0.0, 1.0)] * m, [n] * m, spacing=spacing)


def kernel_model(f: Map, m: int, n: int) -> psom.PSOM:
    """A KernelPSOM through the same n^m lattice samples."""
    return psom.KernelPSOM.from_function(f, [(0.0, 1.0)] * m, [n] * m)


def local_model(f: Map, m: int, n: int) -> psom.PSOM:
    """A Local-PSOM of f on an (n + 3)^m lattice with n^m windows."""
    return psom.LocalPSOM.from_function(f, [(0.0, 1.0)] * m, [n + 3] * m, subgrid=n)
