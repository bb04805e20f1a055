"""Chapter 7 vision examples: Big Dipper (Sect. 7.1), cube pose (Table 7.1, Fig. 7.4),
finger-tip finder (Sect. 7.3)."""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable

import numpy as np
from numpy.typing import NDArray

from ..baselines import nrms
from .._manifold import PSOM
from ..tasks import bigdipper, cube, hand
from . import Context, Result, experiment
from ._common import add_baselines, add_range, mean_norm, plt_or_none

# ---------------------------------------------------------------------- Sect. 7.1
_DIPPER_RANGES = np.array([[-5.0, 5.0], [-5.0, 5.0], [-np.pi / 2, np.pi / 2]])
_DIPPER_SHAPE = (2, 2, 5)


@experiment("sect-7.1", section="7.1", title="Big Dipper: completion from two or more stars",
            plots="fig-7.1")
def sect_7_1(ctx: Context) -> Result:
    res = Result()
    model = PSOM.from_function(lambda p: bigdipper.embedding(p)[:, 3:], _DIPPER_RANGES,
                               _DIPPER_SHAPE, names=bigdipper.NAMES)
    rng = np.random.default_rng(ctx.seed)
    n = 20 if ctx.quick else 100
    P = rng.uniform(_DIPPER_RANGES[:, 0], _DIPPER_RANGES[:, 1], (n, 3))
    X = bigdipper.embedding(P)
    size = np.ptp(bigdipper.star_chart(), axis=0).max()
    pairs = list(itertools.combinations(range(7), 2))
    Q = np.full((len(pairs) * n, 17), np.nan)
    for i, (a, b) in enumerate(pairs):
        cols: list[int] | NDArray[np.integer] = [3 + 2 * a, 4 + 2 * a, 3 + 2 * b, 4 + 2 * b]
        Q[i * n:(i + 1) * n, cols] = X[:, cols]
    T = np.tile(X, (len(pairs), 1))
    comp = model.complete(Q)
    stars = (comp.x[:, 3:] - T[:, 3:]).reshape(-1, 7, 2)
    res.add("any 2 of 7 stars (all 21 pairs)", "mean star position error", None,
            mean_norm(stars) / size, "asterism size")
    res.add("any 2 of 7 stars", "mean |d(xc, yc)|", None,
            mean_norm(comp.x[:, :2] - T[:, :2]) / size, "asterism size")
    res.add("any 2 of 7 stars", "mean |dphi|", None,
            np.degrees(np.mean(np.abs(comp.x[:, 2] - T[:, 2]))), "deg")
    res.add("any 2 of 7 stars", "converged", None, np.mean(comp.converged))
    sigma = 0.02 * size
    for k in (2, 3, 5, 7):
        cols = np.arange(3, 3 + 2 * k)
        Q = np.full_like(X, np.nan)
        Q[:, cols] = X[:, cols] + rng.normal(0.0, sigma, (n, cols.size))
        c = model.complete(Q)
        res.add(f"{k} noisy stars (sigma 2 % of size)", "mean |dphi|", None,
                np.degrees(np.mean(np.abs(c.x[:, 2] - X[:, 2]))), "deg")
    res.notes.append(f"PSOM {'x'.join(map(str, _DIPPER_SHAPE))} over (xc, yc, phi) in "
                     "[-5, 5]^2 x [-90, 90] deg; star positions from the catalogue (gnomonic "
                     f"projection, asterism size {size:.2f} units). The book shows Fig. 7.1 only.")
    plt = plt_or_none(ctx)
    if plt is not None:
        fig, axes = plt.subplots(1, 4, figsize=(12, 3))
        axes[0].plot(*bigdipper.star_chart().T, "k*-")
        axes[0].set_title("training view")
        for ax, j in zip(axes[1:], range(3)):
            i = j * (len(pairs) // 3) * n + j
            ax.plot(*T[i, 3:].reshape(7, 2).T, "ko", mfc="none")
            ax.plot(*comp.x[i, 3:].reshape(7, 2).T, "r+-")
            a, b = pairs[i // n]
            ax.plot(*T[i, 3:].reshape(7, 2)[[a, b]].T, "b*", ms=12)
            ax.set_title(f"from stars {bigdipper.STARS[a]}, {bigdipper.STARS[b]}")
            ax.set_aspect("equal")
        ctx.savefig(fig, "fig-7.1", res)
    return res


# ---------------------------------------------------------------------- Sect. 7.2
def _cube_model(shape: tuple[int, ...], span_deg: float, z_range: tuple[float, float],
                fixed_z: float | None, spacing: str = "equidistant") -> PSOM:
    half = np.radians(span_deg) / 2
    ranges = [(-half, half)] * 3
    if len(shape) == 4:
        ranges.append(z_range)
        return PSOM.from_function(lambda p: cube.embedding(p)[:, 4:], ranges, shape,
                                  spacing=spacing)
    def f(p: np.ndarray) -> np.ndarray:
        return cube.embedding(np.c_[p, np.full(len(p), fixed_z)])[:, 4:]

    rot = PSOM.from_function(f, ranges, shape, spacing=spacing)
    W = rot.weights
    # Keep the 26-column layout with a constant depth column, so every model reads alike.
    W = np.concatenate([W[..., :3], np.full(W.shape[:-1] + (1,), fixed_z), W[..., 3:]], -1)
    return PSOM(W, rot.nodes)


def _cube_model_inverse_depth(shape: tuple[int, ...], span_deg: float,
                              z_range: tuple[float, float], spacing: str) -> PSOM:
    """As `_cube_model` with a depth axis, but the depth lattice equidistant (or Chebyshev)
    in 1/z, the quantity the image scale follows; component 3 still holds z."""
    half = np.radians(span_deg) / 2
    ranges = [(-half, half)] * 3 + [(1.0 / z_range[1], 1.0 / z_range[0])]
    base = PSOM.from_function(lambda p: cube.embedding(np.c_[p[:, :3], 1.0 / p[:, 3]])[:, 4:],
                              ranges, shape, spacing=spacing)
    W = base.weights.copy()
    W[..., 3] = 1.0 / W[..., 3]
    return PSOM(W, base.nodes)


def _cube_poses(rng: np.random.Generator, n: int, span_deg: float, z_range: tuple[float, float],
                fixed_z: float | None) -> NDArray[np.float64]:
    half = np.radians(span_deg) / 2
    P = rng.uniform([-half] * 3 + [z_range[0]], [half] * 3 + [z_range[1]], (n, 4))
    if fixed_z is not None:
        P[:, 3] = fixed_z
    return P


def _points_query(X: NDArray[np.float64], points: Iterable[int]
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    cols = np.concatenate([[4 + 2 * i, 5 + 2 * i] for i in points])
    Q = np.full_like(X, np.nan)
    Q[:, cols] = X[:, cols]
    return Q, cols


def _pose_errors(comp_x: NDArray[np.float64], X: NDArray[np.float64]) -> dict[str, float]:
    ang = np.degrees(np.mean(np.abs(comp_x[:, :3] - X[:, :3]), axis=0))
    n, o = comp_x[:, cube.N_COLUMNS], comp_x[:, cube.O_COLUMNS]
    u = (comp_x[:, cube.U_COLUMNS] - X[:, cube.U_COLUMNS]).reshape(-1, 8, 2)
    return {"dphi": ang[0], "dtheta": ang[1], "dpsi": ang[2],
                "dz": np.mean(np.abs(comp_x[:, 3] - X[:, 3])),
                "dn": mean_norm(n - X[:, cube.N_COLUMNS]),
                "do": mean_norm(o - X[:, cube.O_COLUMNS]),
                "no": np.mean(np.abs(np.sum(n * o, axis=1))),
                "du5": mean_norm(u[:, 4]), "du6": mean_norm(u[:, 5])}


_COLS = ("dphi", "dtheta", "dpsi", "dz", "dn", "do", "no", "du5", "du6")
_QUANT = {"dphi": ("<|dphi|>", "deg"), "dtheta": ("<|dtheta|>", "deg"),
          "dpsi": ("<|dpsi|>", "deg"), "dz": ("<|dz|>", "L"), "dn": ("<|dn|>", ""),
          "do": ("<|do|>", ""), "no": ("<|n.o|>", ""), "du5": ("<|du_P5|>", "L"),
          "du6": ("<|du_P6|>", "L")}

# Table 7.1: group, shape, span (deg), z range (in L), inputs, book values (None = blank).
_T = None
_TABLE_7_1 = [
    ("8 points", (3, 3, 3, 2), 150, (2, 4), 8,
     (2.6, 3.1, 2.9, 0.11, 0.039, 0.046, 0.0084, _T, _T)),
    ("4 points", (3, 3, 3, 2), 150, (2, 4), 4,
     (2.7, 3.2, 2.8, 0.12, 0.043, 0.048, 0.0084, 0.010, 0.0081)),
    ("rotation only", (3, 3, 3), 150, (3, 3), 4,
     (2.6, 3.0, 2.5, _T, 0.046, 0.048, 0.0074, 0.018, 0.012)),
    ("rotation only", (4, 4, 4), 150, (3, 3), 4,
     (0.63, 1.2, 0.93, _T, 0.021, 0.019, 0.0027, 0.013, 0.0063)),
    ("rotation only", (5, 5, 5), 150, (3, 3), 4,
     (0.12, 0.12, 0.094, _T, 0.0034, 0.0027, 0.00042, 0.0017, 0.00089)),
    ("rotational range", (3, 3, 3, 2), 90, (2, 3), 4,
     (0.64, 0.56, 0.53, 0.034, 0.0085, 0.0082, 0.00082, 0.0036, 0.0021)),
    ("rotational range", (3, 3, 3, 2), 120, (2, 3), 4,
     (1.5, 1.5, 1.4, 0.037, 0.021, 0.021, 0.0032, 0.0079, 0.0049)),
    ("rotational range", (3, 3, 3, 2), 150, (2, 3), 4,
     (2.7, 3.2, 2.8, 0.077, 0.044, 0.048, 0.0084, 0.013, 0.010)),
    ("rotational range", (3, 3, 3, 2), 180, (2, 3), 4,
     (6.5, 5.4, 7.0, 0.19, 0.079, 0.098, 0.014, 0.019, 0.016)),
    ("training set size", (3, 3, 3, 3), 150, (2, 4), 4,
     (2.6, 3.2, 2.8, 0.11, 0.043, 0.048, 0.0084, 0.0097, 0.0077)),
    ("training set size", (4, 4, 4, 2), 150, (2, 4), 4,
     (0.49, 0.97, 0.73, 0.12, 0.018, 0.016, 0.0030, 0.0089, 0.0059)),
    ("training set size", (4, 4, 4, 3), 150, (2, 4), 4,
     (0.52, 0.98, 0.71, 0.035, 0.017, 0.014, 0.0026, 0.0082, 0.0053)),
    ("training set size", (5, 5, 5, 3), 150, (2, 4), 4,
     (0.14, 0.13, 0.14, 0.024, 0.0033, 0.0030, 0.00043, 0.0018, 0.0011)),
    ("depth range", (3, 3, 3, 3), 150, (1, 3), 4,
     (_T, _T, _T, 0.12, 0.061, 0.064, 0.0083, _T, 0.025)),
    ("depth range", (3, 3, 3, 3), 150, (3, 5), 4,
     (2.6, 3.2, 2.9, 0.15, 0.042, 0.047, 0.0084, 0.0050, 0.0045)),
    ("distance range", (3, 3, 3, 3), 150, (2, 6), 4,
     (2.6, 3.2, 2.8, 0.20, 0.042, 0.047, 0.0084, 0.0068, 0.0059)),
    ("distance range", (3, 3, 3, 3), 150, (2, 8), 4,
     (2.6, 3.2, 2.9, 0.36, 0.043, 0.048, 0.0084, 0.0057, 0.0052)),
    ("distance range", (5, 5, 5, 3), 150, (2, 8), 4,
     (0.65, 0.73, 0.93, 0.39, 0.016, 0.013, 0.00047, 0.0070, 0.0051)),
    ("distance range", (4, 4, 4, 4), 150, (2, 8), 4,
     (0.44, 0.43, 0.60, 0.14, 0.0097, 0.0083, 0.00042, 0.0043, 0.0029)),
]
_QUICK_ROWS = (0, 1, 2)
#: How the training poses sample each working interval. Sect. 7.2 does not say, so both are
#: run: borders included (the construction of Ch. 4) and the zeros of T_n scaled to the
#: interval, which contracts the border samples inwards (the sampling of Sect. 6.4 / 8.2).
_SAMPLINGS = (("bounded", "equidistant"), ("C-sampled", "chebyshev"))


@experiment("table-7.1", section="7.2.1", title="Cube pose (roll, pitch, yaw, depth) from corners")
def table_7_1(ctx: Context) -> Result:
    res = Result()
    n = 60 if ctx.quick else 500
    rows = [_TABLE_7_1[i] for i in _QUICK_ROWS] if ctx.quick else _TABLE_7_1
    for (r, (group, shape, span, zr, k, book)), (tag, spacing) in itertools.product(
            enumerate(rows), _SAMPLINGS):
        fixed = zr[0] if zr[0] == zr[1] else None
        model = _cube_model(shape, span, zr, fixed, spacing)
        # Both samplings of a row meet the same test poses.
        rng = np.random.default_rng(ctx.seed + r)
        X = cube.embedding(_cube_poses(rng, n, span, zr, fixed))
        Q, cols = _points_query(X, range(k))
        comp = model.complete(Q)
        err = _pose_errors(comp.x, X)
        zlabel = f"z={zr[0]}L" if fixed else f"z {zr[0]}..{zr[1]}L"
        label = f"{group}: {'x'.join(map(str, shape))} {span}deg {zlabel}, {tag}"
        for key, b in zip(_COLS, book):
            if key == "dz" and fixed:
                continue
            if k == 8 and key in ("du5", "du6"):
                continue
            quantity, unit = _QUANT[key]
            res.add(label, quantity, b, err[key], unit)
        if r < 2 and spacing == "equidistant":
            W = model.weights.reshape(-1, model.d)
            def angle_error(p: NDArray[np.float64], X: NDArray[np.float64] = X) -> float:
                return float(np.degrees(np.mean(np.abs(p - X[:, :4])[:, :3])))

            add_baselines(res, ctx, f"{label}", "<|dphi|>, <|dtheta|>, <|dpsi|> mean",
                          angle_error, W[:, cols], W[:, :4], X[:, cols], unit="deg")
            res.add(f"{label} PSOM", "<|dphi|>, <|dtheta|>, <|dpsi|> mean", None,
                    np.mean([err["dphi"], err["dtheta"], err["dpsi"]]), "deg")
    _depth_setups(res, ctx, n)
    res.notes.append(f"{n} random poses per row, uniform in the ranges; pinhole focal length = "
                     "cube edge L; inputs P1..P4 = one corner and its three neighbours "
                     "(non-coplanar); rotation-only rows fix z = 3L (the book does not say "
                     "which depth; with z = 2L..4L the centre). The book's 'distance range' "
                     "rows read as z from 2L over a range of 4 and 6 L (its first such row, "
                     "blank in the book, duplicates the 2..4 L row and is omitted).")
    res.notes.append("Each row is run twice on the same test poses: 'bounded' samples the "
                     "training poses equidistantly with the borders included (Ch. 4's "
                     "construction); 'C-sampled' at the zeros of T_n scaled to each working "
                     "interval, angles and depth alike (the sampling of Sect. 6.4 and 8.2: for "
                     "n = 3 the border samples move 13.4 % of the half-range inwards, e.g. "
                     "+-65 instead of +-75 deg; the PSOM then extrapolates near the borders). "
                     "Sect. 7.2 does not say which it used.")
    res.notes.append("The bounded 3-node rows come out about 1.7 times the book in every "
                     "quantity (angles, depth, n, o, n.o, P5, P6) and the 4- and 5-node rows "
                     "about 1.1-1.5 times. The C-sampled 3-node rows agree with the book within "
                     "about 15 % in nearly every entry, the 4-node rows on average (ratio 0.7-"
                     "1.5), the 5-node rows fall below it (0.4-1.0 times). The "
                     "book's Table 8.2 (3^6 Puma PSOM) shows the same 1.6x between bounded and "
                     "Chebyshev sampling, so the book's Table 7.1 was most likely C-sampled; we "
                     "keep both because the text does not state it.")
    res.notes.append("Ruled out as causes of the 3-node gap (bounded sampling): the rotation "
                     "order (all six axis orders and two Euler conventions give 4.2-7.3 deg on "
                     "the 8-point row); the camera model and depth (the angle errors, ours and "
                     "the book's, do not change with the depth range or at fixed depth, so they "
                     "are set by the rotational interpolation alone); outliers (3-node medians "
                     "equal the means; the 4- and 5-node means do include a few false minima); "
                     "the metric (unit weights instead of Eq. 8.3 change the 3-node angles by "
                     "< 3 %); "
                     "test poses from the inner 80 % of the ranges (slightly larger errors); "
                     "the error measure (mean absolute deviation per angle; n.o as mean |n.o|, "
                     "which C-sampling reproduces at 0.0086 against 0.0084).")
    res.notes.append("Baselines (same training vectors, inverted pairs image points -> pose) for "
                     "the first two rows: mean of the three angle errors.")
    return res


#: The depth-range rows whose set-ups are varied: the z lattice and the test depths
#: (uniform in z or in 1/z), each with both samplings.
_DEPTH_SETUP_GROUP, _DEPTH_SETUP_FAR = "distance range", 8


def _depth_setups(res: Result, ctx: Context, n: int) -> None:
    """Set-up variants of the far 'distance range' rows: how the depth is sampled.

    The book gives the z range, not how its lattice nor its test poses fill it; the image
    scale goes with 1/z, so a lattice (or a test set) equidistant in 1/z is as plausible as
    one in z. Rows: the span of each quantity over {bounded, C-sampled} x {lattice in z,
    in 1/z} x {tests uniform in z, in 1/z}, and whether the book's value lies inside; the
    test poses are the row's own draw (quick: the first such row only).
    """
    far = [(r, row) for r, row in enumerate(_TABLE_7_1)
           if row[0] == _DEPTH_SETUP_GROUP and row[3][1] == _DEPTH_SETUP_FAR]
    for r, (group, shape, span, zr, k, book) in far[:1] if ctx.quick else far:
        values: dict[str, list[float]] = {key: [] for key in _COLS}
        for (_, spacing), lattice, tests in itertools.product(
                _SAMPLINGS, ("z", "1/z"), ("z", "1/z")):
            model = (_cube_model(shape, span, zr, None, spacing) if lattice == "z" else
                     _cube_model_inverse_depth(shape, span, zr, spacing))
            P = _cube_poses(np.random.default_rng(ctx.seed + r), n, span, zr, None)
            if tests == "1/z":
                inverse = (P[:, 3] - zr[0]) / (zr[1] - zr[0])  # the same draw, mapped
                P[:, 3] = 1.0 / (1.0 / zr[0] + inverse * (1.0 / zr[1] - 1.0 / zr[0]))
            X = cube.embedding(P)
            comp = model.complete(_points_query(X, range(k))[0])
            for key, value in _pose_errors(comp.x, X).items():
                values[key].append(value)
        label = (f"{group}: {'x'.join(map(str, shape))} {span}deg z {zr[0]}..{zr[1]}L, "
                 "set-ups (sampling, depth lattice z or 1/z, test depths z or 1/z)")
        for key, b in zip(_COLS, book):
            if b is not None and not (k == 8 and key in ("du5", "du6")):
                quantity, unit = _QUANT[key]
                add_range(res, label, quantity, b, values[key], unit)
    res.notes.append("Set-up rows of the far 'distance range' rows: the book gives the depth "
                     "range but not how the lattice or the test poses fill it; the image scale "
                     "follows 1/z, so each row is rerun with the depth lattice equidistant (or "
                     "Chebyshev) in z or in 1/z and the test depths uniform in z or in 1/z, both "
                     "samplings, on the row's test draw.")


@experiment("fig-7.4", section="7.2.2", title="Noise rejection by sensor fusion (cube pose)",
            plots=True)
def fig_7_4(ctx: Context) -> Result:
    res = Result()
    # A fine lattice, so that the noise and not the interpolation error dominates.
    shape, span, zr = ((3, 3, 3, 2) if ctx.quick else (5, 5, 5, 3)), 150, (2, 4)
    model = _cube_model(shape, span, zr, None)
    n = 60 if ctx.quick else 300
    rng = np.random.default_rng(ctx.seed)
    X = cube.embedding(_cube_poses(rng, n, span, zr, None))
    u = X[:, cube.U_COLUMNS].reshape(n, 8, 2)
    size = np.mean(np.ptp(u, axis=1).max(axis=1))
    levels = (0.0, 0.05, 0.10) if ctx.quick else (0.0, 0.02, 0.04, 0.06, 0.08, 0.10)
    counts = (4, 8) if ctx.quick else (3, 4, 5, 6, 7, 8)
    table = np.zeros((len(levels), len(counts)))
    for i, level in enumerate(levels):
        noisy = X.copy()
        noisy[:, cube.U_COLUMNS] += rng.normal(0.0, level * size, (n, 16))
        for j, k in enumerate(counts):
            Q, _ = _points_query(noisy, range(k))
            comp = model.complete(Q)
            table[i, j] = np.degrees(mean_norm(comp.x[:, :3] - X[:, :3]))
            res.add(f"sigma {100 * level:g} % of image size, {k} points",
                    "<|d(phi, theta, psi)|>", None, table[i, j], "deg")
    res.notes.append(f"{'x'.join(map(str, shape))} PSOM (our choice), 150 deg, z 2..4 L; "
                     f"Gaussian noise on every image coordinate, sigma relative to the mean image "
                     f"extent ({size:.3f} L); the first k corners are fused. The book gives the "
                     "curves only (Fig. 7.4): no values to compare.")
    plt = plt_or_none(ctx)
    if plt is not None:
        fig, ax = plt.subplots(figsize=(5, 4))
        for j, k in enumerate(counts):
            ax.plot(100 * np.array(levels), table[:, j], "o-", label=f"{k} points")
        ax.set_xlabel("noise sigma [% of image size]")
        ax.set_ylabel("mean orientation error [deg]")
        ax.legend()
        ctx.savefig(fig, "fig-7.4", res)
    return res


# ---------------------------------------------------------------------- Sect. 7.3
@experiment("sect-7.3", section="7.3", title="Finger-tip finder on a rendered hand ensemble",
            plots="fig-7.6")
def sect_7_3(ctx: Context) -> Result:
    res = Result()
    images, feats, tips = hand.ensemble()
    train, test = [0, 2, 4, 6], [1, 3, 5]            # +-90, +-30 degrees | 0, +-60 degrees
    W = np.concatenate([feats[:, train], tips[:, train]], axis=-1)
    model = PSOM(W, [hand.CLOSURES, hand.VIEWS[train]])
    X = np.concatenate([feats[:, test], tips[:, test]], axis=-1).reshape(-1, 11)
    Q = X.copy()
    Q[:, 9:] = np.nan
    comp = model.complete(Q)
    truth = X[:, 9:]

    def score(axis: int) -> Callable[[NDArray[np.float64]], float]:
        return lambda p: nrms(p[:, axis:axis + 1], truth[:, axis:axis + 1])

    for axis, name, book in ((0, "x (horizontal)", 0.11), (1, "y (vertical)", 0.23)):
        res.add(f"PSOM 4x4, {name}", "NRMS", book, score(axis)(comp.x[:, 9:]))
    for axis, name, book in ((0, "x", 2.0), (1, "y", 2.4)):
        res.add(f"PSOM 4x4, {name}", "RMS", book,
                np.sqrt(np.mean((comp.x[:, 9 + axis] - truth[:, axis]) ** 2)), "pixel")
    Wf = W.reshape(-1, 11)
    for axis, name in ((0, "x"), (1, "y")):
        add_baselines(res, ctx, f"{name}:", "NRMS", score(axis), Wf[:, :9], Wf[:, 9:], X[:, :9])
    res.notes.append("Synthetic renderings of our articulated hand model (not the book's wooden "
                     "hand photographs): trained on the 16 views at +-30 and +-90 deg, tested on "
                     "the 12 at 0 and +-60 deg. Labels come from the model, so there is no "
                     "labelling noise; binarisation and the Gaussian masks are as in the book.")
    plt = plt_or_none(ctx)
    if plt is not None:
        worst = np.argsort(np.linalg.norm(comp.x[:, 9:] - truth, axis=1))[::-1]
        picks = [worst[len(worst) // 2]] + list(worst[:3])
        timgs = images[:, test].reshape(-1, hand.SIZE, hand.SIZE)
        fig, axes = plt.subplots(1, 4, figsize=(10, 3))
        for ax, i in zip(axes, picks):
            ax.imshow(timgs[i], cmap="gray")
            ax.plot(*truth[i], "gx", ms=10)
            ax.plot(*comp.x[i, 9:], "r+", ms=10)
            ax.axis("off")
        ctx.savefig(fig, "fig-7.6", res)
    return res
