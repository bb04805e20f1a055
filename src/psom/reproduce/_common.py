"""Helpers shared by the reproduction modules (not an experiment module: the name starts with _)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from types import ModuleType

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..baselines import BASELINES, baseline_predictions
from . import Context, Result

__all__ = ["add_baselines", "add_range", "mean_norm", "plt_or_none", "rng"]


def add_baselines(res: Result, ctx: Context, label: str, quantity: str,
                  score: Callable[[NDArray[np.float64]], float], train_in: ArrayLike,
                  train_out: ArrayLike, test_in: ArrayLike, *,
                  grid: Sequence[Sequence[float] | NDArray[np.float64]] | None = None,
                  unit: str = "", methods: Sequence[str] = BASELINES,
                  mlp_hidden: Sequence[int] = (50,)) -> dict[str, NDArray[np.float64]]:
    """Fit the baselines on the PSOM's training samples and add one row per method.

    ``score`` turns a (T, l) prediction into the table's quantity; the rows read
    ``"{label} {method}"`` with book value None. With ``ctx.quick`` only the fast
    scipy baselines (RBF, RGI) run. Returns the predictions.
    """
    if ctx.quick:
        methods = [m for m in methods if m in ("RBF", "RGI")]
    preds = baseline_predictions(train_in, train_out, test_in, grid=grid, seed=ctx.seed,
                                 methods=methods, mlp_hidden=mlp_hidden)
    for name, pred in preds.items():
        res.add(f"{label} {name}", quantity, None, score(pred), unit)
    return preds


def mean_norm(a: ArrayLike, axis: int = -1) -> float:
    """Mean Euclidean norm along ``axis``."""
    return float(np.mean(np.linalg.norm(np.asarray(a, dtype=float), axis=axis)))


def plt_or_none(ctx: Context) -> ModuleType | None:
    """matplotlib.pyplot when ``ctx.plots_dir`` is set, else None."""
    if ctx.plots_dir is None:
        return None
    try:
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - the CLI checks this first
        raise ImportError("figures need matplotlib: pip install 'psom[plots]'") from exc
    return plt


def rng(ctx: Context, salt: int) -> np.random.Generator:
    """The generator of one test set: seeded by ``ctx.seed`` and a fixed per-set ``salt``.

    Experiments that share a salt draw the same points (e.g. table-8.3 and table-8.3-local).
    """
    return np.random.default_rng([ctx.seed, salt])


def add_range(res: Result, label: str, quantity: str, book: float, values: ArrayLike,
              unit: str = "") -> None:
    """Rows for one quantity measured over set-up variants the book leaves open.

    Three rows: the smallest and the largest finite measured value, and whether the book's
    value lies between them (1) or not (0); a fourth, how many variants gave a finite value,
    when some did not (NaN marks one that never reached the measured event). They carry no
    book value themselves, so the report's ratio statistics count only the experiment's own
    set-up.
    """
    v = np.asarray(values, dtype=float).ravel()
    finite = v[np.isfinite(v)]
    lo, hi = (finite.min(), finite.max()) if finite.size else (np.nan, np.nan)
    res.add(label, f"{quantity}: smallest over the set-ups", None, lo, unit)
    res.add(label, f"{quantity}: largest over the set-ups", None, hi, unit)
    res.add(label, f"{quantity}: book value {book:g} inside the range", None,
            float(lo <= book <= hi) if finite.size else np.nan)
    if finite.size < v.size:
        res.add(label, f"{quantity}: set-ups with a finite value (of {v.size})", None,
                finite.size)
