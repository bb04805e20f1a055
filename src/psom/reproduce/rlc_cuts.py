"""The RLC mapping as 2-D cuts of the 4-D manifold: Fig. 6.10 and 6.11 (Sect. 6.6).

A cut fixes two of (R, L, C, f) and varies the other two over their ranges; each grid
point is completed (R, L, C, f) -> (Z, Phi) and compared with Eq. 6.4-6.5. The models
are those of `table-6.1` (Chebyshev samples), built by the same helper.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._manifold import PSOM

from ..tasks import rlc
from . import Context, Result, experiment
from ._common import plt_or_none
from .local_psom import rlc_model

#: Fig. 6.10's cuts of the (3-of-5)^4 L-PSOM: (fixed {name: value}, the two varied names).
#: The book's second cut reads "Z_{0.5 H, 6 uF}(L, C)"; with L and C fixed, (R, f) vary.
CUTS_6_10 = (({"R": 0.0, "C": 1.0}, ("f", "L")), ({"L": 0.5, "C": 6.0}, ("R", "f")),
             ({"L": 1.0, "f": 280.0}, ("R", "C")), ({"R": 0.0, "L": 0.0}, ("f", "C")))
#: Fig. 6.11's cut: Z and Phi over (L, C) at R = 60 ohm, f = 186 Hz.
CUT_6_11 = ({"R": 60.0, "f": 186.0}, ("L", "C"))
#: Fig. 6.11's networks: (label, n, sub-grid or None, node coordinates). Node coordinates as
#: in the table-6.1 rows that match the book: Chebyshev positions for the full PSOMs,
#: equidistant index positions for the L-PSOM.
NETWORKS_6_11 = (("3^4 PSOM", 3, None, "chebyshev"),
                 ("(3-of-5)^4 L-PSOM", 5, 3, "equidistant"),
                 ("5^4 PSOM", 5, None, "chebyshev"))

#: Fig. 6.11's phase plateau: the inductive side of the resonance valley.
PLATEAU_DEG = 45.0


def _cut(fixed: dict[str, float], varied: tuple[str, str], k: int
         ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Inputs (k*k, 4) of a cut, and its two axes."""
    axes = {}
    for name in varied:
        lo, hi = rlc.RANGES[rlc.NAMES.index(name)]
        axes[name] = np.linspace(lo, hi, k)
    A, B = np.meshgrid(axes[varied[0]], axes[varied[1]], indexing="ij")
    T = np.empty((k * k, 4))
    for i, name in enumerate(rlc.NAMES[:4]):
        T[:, i] = fixed[name] if name in fixed else (A if name == varied[0] else B).ravel()
    return T, axes[varied[0]], axes[varied[1]]


def _cut_name(fixed: dict[str, float], varied: tuple[str, str], quantity: str = "Z") -> str:
    units = {"R": "ohm", "L": "H", "C": "uF", "f": "Hz"}
    where = ", ".join(f"{k} = {v:g} {units[k]}" for k, v in fixed.items())
    return f"{quantity}({varied[0]}, {varied[1]}) at {where}"


def _complete(model: PSOM, T: NDArray[np.float64]) -> NDArray[np.float64]:
    return model.complete(np.c_[T, np.full((len(T), 2), np.nan)]).x[:, 4:]


def _surface(ax: Any, a: NDArray[np.float64], b: NDArray[np.float64], Z: NDArray[np.float64],
             varied: tuple[str, str], zlabel: str, title: str) -> None:
    """A surface grid with its contour lines projected on the base, as the book draws them."""
    A, B = np.meshgrid(a, b, indexing="ij")
    ax.plot_wireframe(A, B, Z, rstride=1, cstride=1, lw=0.4)
    ax.contour(A, B, Z, 10, zdir="z", offset=Z.min(), linewidths=0.6, cmap="viridis")
    ax.set_xlabel(varied[0])
    ax.set_ylabel(varied[1])
    ax.set_zlabel(zlabel)
    ax.set_title(title, fontsize="small")


def _add_cut_rows(res: Result, label: str, pred: NDArray[np.float64], goal: NDArray[np.float64],
                  columns: tuple[int, ...] = (0,)) -> None:
    for c in columns:
        quantity, unit = (("Z", "ohm"), ("Phi", "deg"))[c]
        err = pred[:, c] - goal[:, c]
        res.add(label, f"{quantity}-RMS over the cut", None, np.sqrt(np.mean(err ** 2)), unit)
        res.add(label, f"{quantity}-NRMS over the cut", None,
                np.sqrt(np.mean(err ** 2)) / goal[:, c].std())


@experiment("fig-6.10", section="6.6", title="RLC circuit: four 2-D cuts of the (3-of-5)^4 "
            "L-PSOM", plots=True)
def fig_6_10(ctx: Context) -> Result:
    res = Result()
    k = 11 if ctx.quick else 25
    model = rlc_model(5, 3, "equidistant")
    drawn = []
    for fixed, varied in CUTS_6_10:
        T, a, b = _cut(fixed, varied, k)
        goal = rlc.impedance(T)
        pred = _complete(model, T)
        _add_cut_rows(res, _cut_name(fixed, varied), pred, goal)
        drawn.append((fixed, varied, a, b, pred[:, 0], goal[:, 0]))
    res.notes += [
        "The (3-of-5)^4 L-PSOM of table-6.1 (Chebyshev samples, equidistant node "
        "coordinates: the set-up whose table rows match the book); inputs (R, L, C, f), "
        f"output Z; each cut on a {k}x{k} grid over the two varied ranges, default search "
        "margin (0.1 of the domain span).",
        "The book's cuts: Z_{0 ohm, 1 uF}(f, L), Z_{0.5 H, 6 uF}(L, C), Z_{1 H, 280 Hz}(R, C) "
        "and Z_{0 ohm, 0}(f, C). The second names L and C both as fixed and as varied; here "
        "L and C are fixed and (R, f) vary. The fourth's '0' is read as L = 0 H.",
        "NRMS = RMS / standard deviation of the target over the cut; the book shows these cuts "
        "without error values.",
    ]
    plt = plt_or_none(ctx)
    if plt is not None:
        fig = plt.figure(figsize=(12, 9))
        for i, (fixed, varied, a, b, z, _) in enumerate(drawn):
            ax = fig.add_subplot(2, 2, i + 1, projection="3d")
            _surface(ax, a, b, z.reshape(k, k), varied, "Z [ohm]", _cut_name(fixed, varied))
        fig.suptitle("(3-of-5)^4 L-PSOM of the RLC circuit: cuts of one 4-D manifold")
        ctx.savefig(fig, "fig-6.10", res)
    return res


@experiment("fig-6.11", section="6.6", title="RLC circuit: Z(L, C) and Phi(L, C) at R = 60 ohm, "
            "f = 186 Hz for three PSOM networks", plots=True)
def fig_6_11(ctx: Context) -> Result:
    res = Result()
    k = 11 if ctx.quick else 25
    fixed, varied = CUT_6_11
    T, a, b = _cut(fixed, varied, k)
    goal = rlc.impedance(T)
    panels = {"target (Eq. 6.4, 6.5)": goal}
    for label, n, sub, coords in NETWORKS_6_11:
        pred = _complete(rlc_model(n, sub, coords), T)
        _add_cut_rows(res, label, pred, goal, columns=(0, 1))
        # The plateau: Phi beyond the resonance valley changes little; a global polynomial
        # carries the valley's step into it ("overshoots").
        res.add(label, "largest Phi above 90 deg or below -90 deg", None,
                max(0.0, np.abs(pred[:, 1]).max() - 90.0), "deg")
        plateau = goal[:, 1] > PLATEAU_DEG
        res.add(label, f"Phi-RMS on the plateau (target Phi > {PLATEAU_DEG:g} deg)", None,
                np.sqrt(np.mean((pred[plateau, 1] - goal[plateau, 1]) ** 2)), "deg")
        panels[label] = pred
    res.notes += [
        f"R = 60 ohm, f = 186 Hz; L and C over their full ranges on a {k}x{k} grid; inputs "
        "(R, L, C, f), outputs (Z, Phi). Networks of table-6.1 on Chebyshev samples: the 3^4 "
        "and 5^4 PSOMs with Chebyshev node coordinates, the L-PSOM with equidistant ones "
        "(the rows of that table that match the book); default search margin.",
        "NRMS = RMS / standard deviation of the target over the cut. The 'above 90 deg' row: "
        "how far the predicted phase leaves the physically possible +-90 deg (overshoot).",
    ]
    plt = plt_or_none(ctx)
    if plt is not None:
        fig = plt.figure(figsize=(10, 4 * len(panels)))
        for i, (label, values) in enumerate(panels.items()):
            for c, (name, unit) in enumerate((("Z", "ohm"), ("Phi", "deg"))):
                ax = fig.add_subplot(len(panels), 2, 2 * i + c + 1, projection="3d")
                _surface(ax, a, b, values[:, c].reshape(k, k), varied, f"{name} [{unit}]",
                         f"{label}: {_cut_name(fixed, varied, name)}")
        ctx.savefig(fig, "fig-6.11", res)
    return res
