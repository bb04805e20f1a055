"""Tables 9.1-9.3: investment learning with Meta-PSOMs (Sect. 9.3).

Every set-up is simulated (exact pinhole cameras, the Puma's forward kinematics);
the notes of each experiment say what differs from the book's real set-up.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..baselines import BASELINES, baseline_predictions, nrms
from ..errors import ConvergenceWarning
from .._manifold import PSOM
from .._meta import FactorizedMetaPSOM, MetaPSOM
from ..nodes import chebyshev
from ..tasks import cube
from ..tasks.camera import pose, transform
from ..tasks.visuomotor import MonocularSetup, StereoSetup, observe
from .._tbox import FunctionTBox, PSOMTBox
from . import Context, Result, experiment
from ._common import add_range
from ._common import rng as seeded_rng


def _nan(n: int, k: int) -> NDArray[np.float64]:
    return np.full((n, k), np.nan)


# ---------------------------------------------------------------------- Table 9.1
#: Context lattice of Table 9.1: roll, pitch, yaw over 150 degrees, depth 2..4 L (as Table 7.1).
_ANGLE = np.radians(75.0)
_DEPTH = (2.0, 4.0)
#: The test contexts lie inside the prototype lattice; depth is weakly determined by the
#: corner images, and a search free to leave the lattice by half a span (the default)
#: trades depth for a slightly lower context cost. 10 % keeps it near the lattice.
_SEARCH: dict[str, Any] = {"margin": 0.1, "max_iter": 200}


def _chain(x2: np.ndarray, omega: np.ndarray) -> NDArray[np.float64]:
    """T-Box (i): four homogeneous transforms Trans(z) Rz(phi) Ry(theta) Rx(psi)."""
    return transform(pose(*omega), x2)


def _matrix(x2: np.ndarray, omega: np.ndarray) -> NDArray[np.float64]:
    """T-Box (ii): x1 = A x2 + b with the 12 coefficients of the 3 x 4 matrix [A | b]."""
    A = omega.reshape(3, 4)
    return x2 @ A[:, :3].T + A[:, 3]


def _context_lattice(axes: Sequence[ArrayLike]
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
                                NDArray[np.float64]]:
    """Prototype poses (81, 4), corner images (81, 16), frames (81, 4, 4), corners (81, 8, 3)."""
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 4)
    frames = pose(*grid.T)
    return (grid, cube.corner_images(grid).reshape(len(grid), 16), frames,
            transform(frames[:, None], cube.CORNERS))


def _table_9_1_rows(res: Result,
                    variants: dict[str, tuple[PSOMTBox | FunctionTBox, NDArray[np.float64]]],
                    book: Mapping[str, Sequence[float]], tag: str, contexts: NDArray[np.float64],
                    axes: Sequence[ArrayLike], test: NDArray[np.float64],
                    observed: NDArray[np.float64], x2: NDArray[np.float64]) -> None:
    """Invest one Meta-PSOM per T-Box on the prototype lattice ``axes``; add the RMS rows."""
    n_points = len(x2)
    for label, (tbox, omegas) in variants.items():
        meta = MetaPSOM.invest(contexts.reshape(3, 3, 3, 3, 16), omegas, shape=(3, 3, 3, 3),
                               nodes=axes)
        errors, converged = [], 0
        for params, c in zip(test, observed):
            with warnings.catch_warnings():
                # the test contexts include some outside the prototypes' range (EXTRAPOLATED):
                # the book adapts to them all the same, and the row counts the fates
                warnings.simplefilter("ignore", ConvergenceWarning)
                result = meta.adapt(tbox, c, **_SEARCH)
            converged += bool(result.converged)
            if isinstance(tbox, PSOMTBox):
                x1 = tbox.psom.complete(np.column_stack([x2, _nan(n_points, 3)])).x[:, 3:]
            else:
                x1 = tbox(x2)
            errors.append(x1 - transform(pose(*params), x2))
        rms = np.sqrt(np.mean(np.concatenate(errors) ** 2, axis=0))
        for axis, value, ref in zip("xyz", rms, book[label]):
            res.add(label + tag, f"{axis}-RMS", ref, value, "L")
        res.add(label + tag, "Meta-PSOM converged", None, converged / len(test), "fraction")


@experiment("table-9.1", section="9.3.1",
            title="camera-to-object coordinate transform: three T-Boxes under one Meta-PSOM")
def table_9_1(ctx: Context) -> Result:
    n_contexts, n_points = (10, 30) if ctx.quick else (50, 100)
    # the 2x2x2 T-PSOM lattice holds the corners in C order of (x, y, z) = (-,+) per axis
    lattice = np.stack(np.meshgrid(*[[-0.5, 0.5]] * 3, indexing="ij"), -1).reshape(8, 3)
    order = [int(np.flatnonzero(np.all(cube.CORNERS == c, axis=1))[0]) for c in lattice]
    t_psom = PSOM(np.concatenate([lattice, lattice], 1).reshape(2, 2, 2, 6),
                  [np.array([-0.5, 0.5])] * 3)
    book = {"(i) (phi, theta, psi, z)": (0.025, 0.023, 0.14), "(ii) {A_ij}": (0.016, 0.015, 0.14),
            "(iii) PSOM": (0.015, 0.014, 0.12)}
    rng = seeded_rng(ctx, 91)
    test = np.column_stack([rng.uniform(-_ANGLE, _ANGLE, (n_contexts, 3)),
                            rng.uniform(*_DEPTH, n_contexts)])
    x2 = rng.uniform(-0.5, 0.5, (n_points, 3))
    observed = cube.corner_images(test).reshape(n_contexts, 16)
    res = Result()
    # The prototype contexts sample the ranges with the borders included, and (rows tagged
    # "C-sampled") at the T_3 zeros as in table-7.1, whose C-sampled rows match the book.
    lattices = {"": [np.linspace(-_ANGLE, _ANGLE, 3)] * 3 + [np.linspace(*_DEPTH, 3)],
                ", C-sampled": [chebyshev(3, -_ANGLE, _ANGLE)] * 3 + [chebyshev(3, *_DEPTH)]}
    for tag, axes in lattices.items():
        grid, contexts, frames, corners_x1 = _context_lattice(axes)
        variants: dict[str, tuple[PSOMTBox | FunctionTBox, NDArray[np.float64]]] = {
            "(i) (phi, theta, psi, z)": (FunctionTBox(_chain, grid[0]), grid),
            "(ii) {A_ij}": (FunctionTBox(_matrix, frames[0, :3].ravel()),
                            frames[:, :3].reshape(len(grid), 12)),
            "(iii) PSOM": (PSOMTBox(t_psom, [3, 4, 5]),
                           corners_x1[:, order].transpose(0, 2, 1).reshape(len(grid), 24)),
        }
        _table_9_1_rows(res, variants, book, tag, contexts, axes, test, observed, x2)
    grid, contexts, frames, corners_x1 = _context_lattice(lattices[""])
    # baselines from the same investment data: the Meta-PSOM of (i) replaced by a regressor
    # c -> pose, and one regressor (c, x2) -> x1 for the whole task (the samples of (iii))
    truth = np.concatenate([transform(pose(*p), x2) for p in test])
    methods = _baseline_methods(ctx)
    poses = baseline_predictions(contexts, grid, observed, seed=ctx.seed, methods=methods)
    n_corners = len(cube.CORNERS)
    joint = baseline_predictions(
        np.hstack([np.repeat(contexts, n_corners, axis=0), np.tile(cube.CORNERS, (len(grid), 1))]),
        corners_x1.reshape(-1, 3),
        np.hstack([np.repeat(observed, n_points, axis=0), np.tile(x2, (n_contexts, 1))]),
        seed=ctx.seed, methods=methods)
    for label, preds in (("(i) with {}: c -> (phi, theta, psi, z)", poses),
                         ("{}: (c, x2) -> x1 on the 81 x 8 corner samples", joint)):
        for name, pred in preds.items():
            x1 = (np.concatenate([transform(pose(*p), x2) for p in pred])
                  if pred.shape[1] == 4 else pred)
            rms = np.sqrt(np.mean((x1 - truth) ** 2, axis=0))
            for axis, value in zip("xyz", rms):
                res.add(label.format(name), f"{axis}-RMS", None, value, "L")
    res.notes += [
        f"Simulated: cube of edge L, pinhole camera (focal length L) at the origin; contexts on a "
        f"3x3x3x3 Meta-PSOM lattice over phi, theta, psi in +-75 deg and z in {_DEPTH} L (the "
        "150 deg / 2 L case of Table 7.1); context observation = the 8 corner images (16 values); "
        f"{n_contexts} random contexts x {n_points} points uniform in the cube volume.",
        "The book does not state its lattice, ranges or focal length for Table 9.1; these are "
        "our choice, so only the pattern (z error much larger than x, y; (ii), (iii) <= (i)) "
        "compares.",
        "(ii) and (iii) give the same numbers here: with exact data the corners of the 2x2x2 "
        "T-PSOM are an affine image of [A | b], and the trilinear T-PSOM reproduces affine maps, "
        "so both interpolate the same quantity. The book's small difference comes from its data.",
        "All three share the Meta-PSOM search (on the 16 context components only), so the pose "
        "error of that search dominates. Search margin 0.1 (default 0.5 doubles the z-RMS "
        "through depth extrapolation on a few contexts).",
        "Rows without a tag: prototype contexts with the borders of the ranges included; their "
        "RMS is about 1.6-2.1 times the book's, the factor of table-7.1's bounded 3-node rows "
        "(mean angle errors about 4.5 deg against 2.6-3.2). With the bounded lattice the depth "
        "is biased low: at the true pose the interpolated corner images are too small (3 nodes "
        "over +-75 deg, worst at large angles) and the search makes up the image size with a "
        "smaller depth. 'C-sampled' rows take the prototype contexts at the T_3 zeros of each "
        "range (border samples 13.4 % of the half-range inwards, Sect. 6.4 / 8.2), as table-7.1's "
        "C-sampled rows, which match that table; the test contexts still cover the full ranges. "
        "Neither Sect. 7.2 nor 9.3.1 states the sampling.",
        "Baselines (book: none), trained on the same investment data: '(i) with X' replaces "
        "the Meta-PSOM of (i) by a regressor from the 16 corner-image coordinates to the pose, "
        "trained on the 81 prototype contexts, then applies the same chain of transforms; "
        "'X: (c, x2) -> x1' is one regressor for the whole task over the 81 x 8 corner "
        "correspondences the 2x2x2 T-PSOMs of (iii) are built from (context observation as "
        "extra input). RGI does not apply (the inputs are images, not a grid). "
        + ("Quick mode: RBF only." if ctx.quick else ""),
    ]
    return res


# ---------------------------------------------------------------------- Table 9.2
#: On-line fine-tuning after the one-shot step: learning rate of Eq. 4.14 and the counts
#: of further observations after which the error is reported (cumulative).
_FINE_RATE = 0.3
_FINE_STEPS = (10, 50)


def _baseline_methods(ctx: Context) -> tuple[str, ...]:
    # quick mode keeps to the fast scipy interpolators, as every other reproduction does
    return ("RBF", "RGI") if ctx.quick else BASELINES


def _t_psom_errors(model: PSOM, X: np.ndarray, U: np.ndarray, U_seen: np.ndarray
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Cartesian error of u -> x and pixel error of x -> u for one T-PSOM (mm, pixel)."""
    n = len(X)
    x = model.complete(np.column_stack([_nan(n, 2), U_seen])).x[:, :2]
    u = model.complete(np.column_stack([X[:, :2], _nan(n, 2)])).x[:, 2:]
    return x - X[:, :2], u - U


def _minus(pred: np.ndarray | None, truth: np.ndarray) -> NDArray[np.float64] | None:
    """Error vectors of a baseline's predictions (None where the method did not apply)."""
    return None if pred is None else pred - truth


def _pair_baselines(ctx: Context, samples: np.ndarray, queries_x: np.ndarray,
                    queries_u: np.ndarray, *,
                    grid: Sequence[Sequence[float] | NDArray[np.float64]] | None = None,
                    context: NDArray[np.float64] | None = None,
                    context_q: NDArray[np.float64] | None = None
                    ) -> dict[str, tuple[NDArray[np.float64] | None, NDArray[np.float64] | None]]:
    """Baseline (u -> x, x -> u) predictions from [x, y, u, v] samples (N, 4).

    With ``context`` (N, c) / ``context_q`` (T, c) the context is an extra input.
    Returns ``{name: (x_pred or None, u_pred or None)}``.
    """
    extra = (lambda a, c: a) if context is None else (lambda a, c: np.hstack([c, a]))
    methods = _baseline_methods(ctx)
    ux = baseline_predictions(extra(samples[:, 2:], context), samples[:, :2],
                              extra(queries_u, context_q), seed=ctx.seed, methods=methods)
    xu = baseline_predictions(extra(samples[:, :2], context), samples[:, 2:],
                              extra(queries_x, context_q), grid=grid, seed=ctx.seed,
                              methods=methods)
    return {m: (ux.get(m), xu.get(m)) for m in methods if m in ux or m in xu}


@experiment("table-9.2", section="9.3.2",
            title="monocular visuo-motor coordination: direct T-PSOM vs. Meta-PSOM one-shot")
def table_9_2(ctx: Context) -> Result:
    n_cameras, n_points = (3, 30) if ctx.quick else (10, 100)
    setup = MonocularSetup()
    res = Result()
    book: dict[tuple[str | None, str], tuple[float | None, float | None]]
    book = {("direct", "ux"): (2.2, 0.021), ("meta", "ux"): (3.8, 0.036),
            ("direct", "xu"): (1.2, 0.016), ("meta", "xu"): (2.2, 0.028)}
    directions = (("ux", "pixel u -> x: Cartesian error", "mm"),
                  ("xu", "Cartesian x -> u: pixel error", "pixel"))
    half = setup.workspace / 2
    grid = [np.linspace(-half, half, setup.grid) + setup.fixation[v] for v in (0, 1)]
    for noise in (0.0, 1.0):
        rng = seeded_rng(ctx, 92)
        tune_rng = seeded_rng(ctx, 94)  # its own stream: the one-shot rows stay comparable
        protos = [setup.camera(r, a) for r, a in setup.prototype_positions().reshape(-1, 2)]
        tboxes = [PSOMTBox(setup.t_psom(c, noise, rng), ["u", "v"]) for c in protos]
        u_ref = np.array([observe(c, setup.reference, noise, rng) for c in protos])
        meta = MetaPSOM.invest(u_ref, tboxes, shape=(3, 3))
        tbox = PSOMTBox(setup.t_psom(protos[4]), ["u", "v"])
        tag = "+-1 pixel noise" if noise else "noise-free"
        rows = {"direct": f"directly trained T-PSOM, {tag}",
                "meta": f"T-PSOM with Meta-PSOM, {tag}"}
        rows.update({f"tuned{k}": f"T-PSOM with Meta-PSOM + {k} on-line steps, {tag}"
                     for k in _FINE_STEPS})
        rows["nearest"] = f"nearest prototype T-PSOM, {tag}"
        errs: dict[str, list[tuple[Any, Any]]] = {key: [] for key in rows}
        base: dict[str, list[tuple[Any, Any]]] = {}  # (label) -> list of (ux, xu) error pairs
        targets: dict[str, list[NDArray[np.float64]]] = {"ux": [], "xu": []}
        queries: dict[str, list[NDArray[np.float64]]] = {"x": [], "u": [], "c": []}
        converged = 0
        for r, a in setup.random_positions(n_cameras, rng):
            cam = setup.camera(r, a)
            X = setup.random_points(n_points, rng)
            U = cam.project(X)
            U_seen = observe(cam, X, noise, rng)
            c = observe(cam, setup.reference, noise, rng)
            converged += bool(meta.adapt(tbox, c).converged)
            nearest = tboxes[int(np.argmin(np.linalg.norm(u_ref - c, axis=1)))].psom
            direct = setup.t_psom(cam, noise, rng)
            # the pixel "truth" of x -> u is itself a detection, as in the real set-up
            truth = U_seen if noise else U
            for kind, model in (("direct", direct), ("meta", tbox.psom), ("nearest", nearest)):
                errs[kind].append(_t_psom_errors(model, X, truth, U_seen))
            # further observations of the same camera position: the robot visits random
            # table points and the camera detects the tip (with the same noise)
            X_more = setup.random_points(_FINE_STEPS[-1], tune_rng)
            more = np.column_stack([X_more[:, :2], observe(cam, X_more, noise, tune_rng)])
            done = 0
            for k in _FINE_STEPS:
                tbox.fine_tune(more[done:k], rate=_FINE_RATE)
                done = k
                errs[f"tuned{k}"].append(_t_psom_errors(tbox.psom, X, truth, U_seen))
            for name, (x_pred, u_pred) in _pair_baselines(
                    ctx, direct.weights.reshape(-1, 4), X[:, :2], U_seen, grid=grid).items():
                base.setdefault(f"{name} on the same 9 samples, {tag}", []).append(
                    (_minus(x_pred, X[:, :2]), _minus(u_pred, truth)))
            targets["ux"].append(X[:, :2])
            targets["xu"].append(U)
            queries["x"].append(X[:, :2])
            queries["u"].append(U_seen)
            queries["c"].append(np.repeat(c[None], n_points, axis=0))
        # one regressor for all camera positions: the 9 prototypes' samples, u_ref as input
        samples = np.concatenate([t.psom.weights.reshape(-1, 4) for t in tboxes])
        context = np.repeat(u_ref, samples.shape[0] // len(u_ref), axis=0)
        Xq, Uq, Cq = (np.concatenate(queries[k]) for k in "xuc")
        truth_all = np.concatenate(queries["u"]) if noise else np.concatenate(targets["xu"])
        for name, (x_pred, u_pred) in _pair_baselines(ctx, samples, Xq, Uq, context=context,
                                                      context_q=Cq).items():
            base[f"{name} on the 81 prototype samples, u_ref as input, {tag}"] = [
                (_minus(x_pred, Xq), _minus(u_pred, truth_all))]
        labelled: list[tuple[str, list[tuple[Any, Any]], str | None]]
        labelled = [(rows[k], errs[k], k) for k in rows] + [(k, v, None) for k, v in base.items()]
        for label, err_list, key in labelled:
            for j, (direction, what, unit) in enumerate(directions):
                if err_list[0][j] is None:
                    continue
                delta = np.concatenate([e[j] for e in err_list])
                target = np.concatenate(targets[direction])
                ref = book.get((key, direction), (None, None)) if noise else (None, None)
                res.add(label, f"{what} (mean)", ref[0], np.linalg.norm(delta, axis=1).mean(),
                        unit)
                res.add(label, f"{what} (NRMS)", ref[1], nrms(target + delta, target))
        res.add(f"Meta-PSOM, {tag}", "converged", None, converged / n_cameras, "fraction")
    _monocular_setups(res, ctx, book, directions)
    res.notes += [
        "Simulated: exact pinhole camera (f = 800 pixel, no lens distortion) at 800 mm tripod "
        "height, re-aimed at the work-space centre on the table, zero roll; 3x3 radial grid of "
        "training positions at 650-1650 mm horizontal distance over a 50 deg sector; reference "
        "point u_ref = image of a fixed point 150 mm above the table beside the work space; "
        f"T-PSOM 3x3 over a 300x300 mm square on the table; {n_cameras} random camera positions "
        f"x {n_points} random table points.",
        "Book values are printed beside the '+-1 pixel noise' rows (uniform +-1 pixel on every "
        "detected image point: training images, u_ref, test inputs and the pixel truth of "
        "x -> u). The real set-up also has lens distortion and hand-placed tripods, which the "
        "simulation lacks; that is why our noise-free direct T-PSOM is far better than 2.2 mm.",
        "NRMS = RMS |error vector| / RMS |target - mean target| (mm or pixel).",
        "'nearest prototype' = the T-PSOM of the training camera position whose u_ref is "
        "nearest, without adaptation: what one-shot adaptation improves on.",
        f"'+ k on-line steps': after the one-shot step the robot visits k random table points "
        f"and the camera detects them (same noise); PSOMTBox.fine_tune applies Eq. 4.14 to the "
        f"pixel components (best match located by the robot position), constant rate "
        f"{_FINE_RATE} (0.1 learns slower, 0.5 follows the +-1 pixel noise more; not tuned "
        f"further). The book only says the T-PSOM 'can certainly be fine-tuned' (no numbers).",
        "Baselines (book: none): 'on the same 9 samples' = a regressor trained, after each "
        "camera move, on the 9 samples of the directly trained T-PSOM, u -> x and x -> u "
        "separately (RGI: bilinear on the 3x3 lattice, x -> u only); 'on the 81 prototype "
        "samples, u_ref as input' = the one-shot alternative a user would build from the "
        "investment data: one regressor (u_ref, u) -> x and one (u_ref, x) -> u over all 9 "
        "prototype positions x 9 samples, queried with the one new u_ref. "
        + ("Quick mode: RBF and RGI only." if ctx.quick else ""),
    ]
    return res


#: Camera geometries the book leaves open (Sect. 9.3.2 gives a tripod camera and a table):
#: each varies one field of `MonocularSetup` around our choice.
MONOCULAR_SETUPS: tuple[dict[str, Any], ...] = (
    {}, {"height": 600.0}, {"height": 1000.0}, {"radii": (500.0, 1300.0)},
    {"radii": (800.0, 2000.0)}, {"sector": np.radians(30.0)},
    {"sector": np.radians(70.0)}, {"focal": 600.0}, {"focal": 1000.0},
    {"reference": np.array([0.0, -150.0, 250.0])},
    {"reference": np.array([120.0, -100.0, 50.0])})


def _monocular_setups(res: Result, ctx: Context,
                      book: Mapping[tuple[str | None, str], Sequence[float | None]],
                      directions: Sequence[tuple[str, str, str]]) -> None:
    """Table 9.2's Meta-PSOM rows (+-1 pixel) over the camera geometries: their span."""
    n_cameras, n_points = (2, 20) if ctx.quick else (6, 60)
    values: dict[tuple[str, str], list[float]] = {}
    for fields in MONOCULAR_SETUPS[:3] if ctx.quick else MONOCULAR_SETUPS:
        setup = MonocularSetup(**fields)
        rng = seeded_rng(ctx, 95)
        protos = [setup.camera(r, a) for r, a in setup.prototype_positions().reshape(-1, 2)]
        tboxes = [PSOMTBox(setup.t_psom(c, 1.0, rng), ["u", "v"]) for c in protos]
        u_ref = np.array([observe(c, setup.reference, 1.0, rng) for c in protos])
        meta = MetaPSOM.invest(u_ref, tboxes, shape=(3, 3))
        tbox = PSOMTBox(setup.t_psom(protos[4]), ["u", "v"])
        errors: list[tuple[NDArray[np.float64], NDArray[np.float64]]] = []
        targets: dict[str, list[NDArray[np.float64]]] = {"ux": [], "xu": []}
        for r, a in setup.random_positions(n_cameras, rng):
            cam = setup.camera(r, a)
            X = setup.random_points(n_points, rng)
            U_seen = observe(cam, X, 1.0, rng)
            meta.adapt(tbox, observe(cam, setup.reference, 1.0, rng))
            errors.append(_t_psom_errors(tbox.psom, X, U_seen, U_seen))
            targets["ux"].append(X[:, :2])
            targets["xu"].append(cam.project(X))
        for j, (direction, _, _) in enumerate(directions):
            delta = np.concatenate([e[j] for e in errors])
            target = np.concatenate(targets[direction])
            values.setdefault((direction, "mean"), []).append(
                np.linalg.norm(delta, axis=1).mean())
            values.setdefault((direction, "NRMS"), []).append(nrms(target + delta, target))
    for direction, what, unit in directions:
        for k, kind in enumerate(("mean", "NRMS")):
            ref = book[("meta", direction)][k]
            assert ref is not None  # the Meta-PSOM rows all have book values
            add_range(res, "T-PSOM with Meta-PSOM, +-1 pixel noise, camera set-ups (height, "
                      "radii, sector, focal length, reference point)", f"{what} ({kind})",
                      ref, values[(direction, kind)],
                      unit if kind == "mean" else "")
    res.notes.append(
        "Set-up rows ('camera set-ups'): the Meta-PSOM rows with +-1 pixel noise rerun for "
        "camera geometries the book does not give, one field of MonocularSetup changed at a "
        "time: tripod height 600 / 1000 mm, radii 500-1300 / 800-2000 mm, sector 30 / 70 deg, "
        "focal length 600 / 1000 pixel, reference point (0, -150, 250) / (120, -100, 50) mm, "
        f"and ours; {n_cameras} random camera positions x {n_points} points each "
        f"({'quick: the first three set-ups' if ctx.quick else 'fewer than the main rows'}).")


# ---------------------------------------------------------------------- Table 9.3
_X, _THETA, _U = slice(0, 3), slice(3, 9), slice(9, 13)


def _stereo_errors(setup: StereoSetup, model: PSOM, X: np.ndarray, U: np.ndarray,
                   U_seen: np.ndarray) -> dict[str, NDArray[np.float64]]:
    """Error vectors of u -> x (mm), x -> u (pixel, both cameras) and u -> theta -> x (mm)."""
    n = len(X)
    q = np.full((n, model.d), np.nan)
    q[:, _U] = U_seen
    out = model.complete(q).x
    q = np.full((n, model.d), np.nan)
    q[:, _X] = X
    u = model.complete(q).x[:, _U]
    return {"ux": out[:, _X] - X, "xu": u - U, "ut": setup.position(out[:, _THETA]) - X}


@experiment("table-9.3", section="9.3.3",
            title="stereo visuo-motor coordination with two factorized Meta-PSOMs")
def table_9_3(ctx: Context) -> Result:
    n_setups, n_points = (3, 30) if ctx.quick else (10, 100)
    setup = StereoSetup()
    book = {("direct", "ux"): (1.4, 0.008), ("meta", "ux"): (4.4, 0.025),
            ("direct", "xu"): (1.2, 0.010), ("meta", "xu"): (3.3, 0.025),
            ("direct", "ut"): (3.8, 0.023), ("meta", "ut"): (5.4, 0.030)}
    directions = (("ux", "pixel u -> x: Cartesian error", "mm"),
                  ("xu", "Cartesian x -> u: pixel error", "pixel"),
                  ("ut", "pixel u -> theta: Cartesian error", "mm"))
    grid = setup.prototype_positions().reshape(-1, 2)
    lattice_x = setup.nodes().reshape(-1, 3)
    lattice_theta = setup.node_angles().reshape(-1, 6)
    axes = [np.unique(lattice_x[:, v]) for v in range(3)]
    methods = _baseline_methods(ctx)
    res = Result()
    for noise in (0.0, 1.0):
        rng = seeded_rng(ctx, 93)
        parts, images, refs = [], [], []
        for side in (0, 1):
            cams = [setup.camera(side, a, b) for a, b in grid]
            # one camera's part of the T-PSOM weights does not depend on the other camera
            omegas = [PSOMTBox(setup.t_psom([c, c], noise, rng), [9, 10]).omega for c in cams]
            u_ref = np.array([observe(c, setup.reference, noise, rng) for c in cams])
            parts.append(MetaPSOM.invest(u_ref, omegas, shape=(3, 3)))
            images.append(np.array(omegas).reshape(len(cams), 2, -1).transpose(0, 2, 1))
            refs.append(u_ref)
        meta = FactorizedMetaPSOM(parts)
        tbox = PSOMTBox(setup.t_psom([setup.camera(0, 0, 0), setup.camera(1, 0, 0)]),
                        ["uL", "vL", "uR", "vR"])
        tag = "+-1 pixel noise" if noise else "noise-free"
        errs: dict[str, list[dict[str, Any]]] = {"direct": [], "meta": []}
        base: dict[str, list[dict[str, Any]]] = {}
        targets: dict[str, list[NDArray[np.float64]]] = {"ux": [], "xu": [], "ut": []}
        queries: dict[str, list[NDArray[np.float64]]] = {"x": [], "u": [], "c": [], "truth": []}
        converged = 0
        for _ in range(n_setups):
            cams = [setup.camera(side, *rng.uniform(-1, 1, 2)) for side in (0, 1)]
            X = setup.random_points(n_points, rng)
            U = np.concatenate([c.project(X) for c in cams], axis=1)
            U_seen = U + (rng.uniform(-noise, noise, U.shape) if noise else 0.0)
            c = np.concatenate([observe(c, setup.reference, noise, rng) for c in cams])
            results = meta.adapt(tbox, [c[:2], c[2:]])
            converged += all(bool(r.converged) for r in results)
            # the pixel "truth" of x -> u is itself a detection, as in the real set-up
            truth = U_seen if noise else U
            direct = setup.t_psom(cams, noise, rng)
            errs["direct"].append(_stereo_errors(setup, direct, X, truth, U_seen))
            errs["meta"].append(_stereo_errors(setup, tbox.psom, X, truth, U_seen))
            W = direct.weights.reshape(-1, direct.d)
            fits = {"ux": baseline_predictions(W[:, _U], W[:, _X], U_seen, seed=ctx.seed,
                                               methods=methods),
                    "xu": baseline_predictions(W[:, _X], W[:, _U], X, grid=axes, seed=ctx.seed,
                                               methods=methods),
                    "ut": baseline_predictions(W[:, _U], W[:, _THETA], U_seen, seed=ctx.seed,
                                               methods=methods)}
            for name in methods:
                base.setdefault(f"{name} on the same 27 samples, {tag}", []).append(
                    _stereo_baseline_errors(setup, fits, name, X, truth))
            for part, value in (("x", X), ("u", U_seen), ("truth", truth),
                                ("c", np.repeat(c[None], n_points, axis=0))):
                queries[part].append(value)
            targets["ux"].append(X)
            targets["ut"].append(X)
            targets["xu"].append(U)
        # one-shot alternative from the investment data: the nine recordings j (left camera
        # at its grid position j, right camera at its grid position j), context as input
        n_lat = len(lattice_x)
        C = np.repeat(np.hstack(refs), n_lat, axis=0)                     # (9 * 27, 4)
        UL, UR = (im.reshape(-1, 2) for im in images)
        Xs, Ts = np.tile(lattice_x, (len(grid), 1)), np.tile(lattice_theta, (len(grid), 1))
        Xq, Uq, Cq, truth_q = (np.concatenate(queries[k]) for k in ("x", "u", "c", "truth"))
        inputs, q_inputs = np.hstack([C, UL, UR]), np.hstack([Cq, Uq])
        fits = {"ux": baseline_predictions(inputs, Xs, q_inputs, seed=ctx.seed, methods=methods),
                "ut": baseline_predictions(inputs, Ts, q_inputs, seed=ctx.seed, methods=methods)}
        # x -> u factorizes by camera: (u_ref of that camera, x) -> its image
        sides = [baseline_predictions(np.hstack([C[:, 2 * i:2 * i + 2], Xs]), im,
                                      np.hstack([Cq[:, 2 * i:2 * i + 2], Xq]), seed=ctx.seed,
                                      methods=methods) for i, im in enumerate((UL, UR))]
        fits["xu"] = {m: np.hstack([sd[m] for sd in sides]) for m in sides[0] if m in sides[1]}
        for name in methods:
            base[f"{name} on the 9 x 27 prototype samples, u_ref as input, {tag}"] = [
                _stereo_baseline_errors(setup, fits, name, Xq, truth_q)]
        labelled: list[tuple[str, list[dict[str, Any]], str | None]]
        labelled = ([(f"directly trained T-PSOM, {tag}", errs["direct"], "direct"),
                     (f"T-PSOM with Meta-PSOMs, {tag}", errs["meta"], "meta")]
                    + [(k, v, None) for k, v in base.items()])
        for label, err_list, key in labelled:
            for direction, what, unit in directions:
                if err_list[0].get(direction) is None:
                    continue
                delta = np.concatenate([e[direction] for e in err_list])
                target = np.concatenate(targets[direction])
                if direction == "xu":       # mean over both cameras of the 2-D pixel error
                    mean = np.linalg.norm(delta.reshape(-1, 2, 2), axis=2).mean()
                else:
                    mean = np.linalg.norm(delta, axis=1).mean()
                ref = book[(key, direction)] if noise and key else (None, None)
                res.add(label, f"{what} (mean)", ref[0], mean, unit)
                res.add(label, f"{what} (NRMS)", ref[1], nrms(target + delta, target))
        res.add(f"Meta-PSOMs, {tag}", "converged", None, converged / n_setups, "fraction")
    _stereo_setups(res, ctx, book, directions, setup)
    res.notes += [
        "Simulated: Puma 560 (FGL parameters, psom.kinematics) with the gripper pointing down; "
        "T-PSOM 3x3x3 over a 400x400x300 mm box centred at (100, 450, -150) mm in the base "
        "frame, components (x, theta1..6, uL, vL, uR, vR), the joint angles by exact inverse "
        "kinematics of the 27 lattice points; two exact pinhole cameras (f = 800 pixel) each on "
        "its own 3x3 square grid of 1x1 m at 1250 mm from the work-space centre, 45 deg left and "
        "right of the robot's line of sight, 500 mm above the centre, re-aimed at it; "
        "context = image of one reference point per camera; two 3x3 Meta-PSOMs (left, right) "
        f"each learn 54 weights; {n_setups} random camera pairs x {n_points} random points.",
        "Book values beside the '+-1 pixel noise' rows (uniform +-1 pixel on every detection). "
        "The real set-up has lens distortion and hand-placed tripods; the simulation has none.",
        "x -> u pixel error: mean of the 2-D image error over both cameras; NRMS over the "
        "4-vector (uL, vL, uR, vR). u -> theta: Cartesian error of the Puma's forward "
        "kinematics at the completed joint angles; it is dominated by the 3x3x3 interpolation "
        "of the joint angles (about 5.7 mm even noise-free), as the book's 3.8 vs 1.4 mm shows "
        "too.",
        "Our one-shot errors are below the book's: the simulated geometry is exact and smooth, "
        "so the weights interpolate well between prototype camera positions; the reference "
        "point (250 mm towards the robot, 150 mm above the centre) was chosen so that its "
        "image changes well-conditioned with both tripod coordinates of either camera.",
        "Baselines (book: none): 'on the same 27 samples' = regressors trained after each camera "
        "move on the 27 samples of the directly trained T-PSOM, one per direction (u -> x, "
        "x -> u, u -> theta, the last scored through the forward kinematics; RGI: trilinear on "
        "the lattice, x -> u only). 'on the 9 x 27 prototype samples, u_ref as input' = the "
        "one-shot alternative from the same investment data, read as the book's nine "
        "recordings (both cameras at their grid position j together): (u_ref^L, u_ref^R, u) -> x "
        "and -> theta over 243 samples, and per camera (u_ref, x) -> its image for x -> u. The "
        "context inputs of u -> x only cover the 9 recorded pairs, not the independent moves "
        "of the test pairs: the factorization the Meta-PSOMs exploit is not available to "
        "them. " + ("Quick mode: RBF and RGI only." if ctx.quick else ""),
    ]
    return res


#: Stereo geometries the book leaves open (Sect. 9.3.3: two tripod cameras and the Puma):
#: each varies one field of `StereoSetup` around our choice.
STEREO_SETUPS: tuple[dict[str, Any], ...] = (
    {}, {"distance": 1000.0}, {"distance": 1600.0}, {"height": 300.0},
    {"height": 800.0}, {"azimuths": (np.radians(-30.0), np.radians(30.0))},
    {"azimuths": (np.radians(-60.0), np.radians(60.0))}, {"focal": 600.0},
    {"focal": 1200.0})
#: The rows whose set-ups are varied: the directly trained T-PSOM's u -> x and u -> theta.
_STEREO_VARIED = ("ux", "ut")


def _stereo_setups(res: Result, ctx: Context, book: Mapping[tuple[str, str], Sequence[float]],
                   directions: Sequence[tuple[str, str, str]], setup: StereoSetup) -> None:
    """Table 9.3's direct T-PSOM rows (+-1 pixel) over the stereo geometries: their span.

    ``setup`` is the experiment's own; only its camera fields change here (and are put back),
    so the lattice's joint angles (an inverse kinematics solve per node, seconds) are reused.
    """
    n_setups, n_points = (2, 20) if ctx.quick else (5, 60)
    values: dict[tuple[str, str], list[float]] = {}
    ours = {key: getattr(setup, key) for fields in STEREO_SETUPS for key in fields}
    for fields in STEREO_SETUPS[:3] if ctx.quick else STEREO_SETUPS:
        for key, value in ours.items():
            setattr(setup, key, fields.get(key, value))
        rng = seeded_rng(ctx, 96)
        errors, targets = [], []
        for _ in range(n_setups):
            cams = [setup.camera(side, *rng.uniform(-1, 1, 2)) for side in (0, 1)]
            X = setup.random_points(n_points, rng)
            U_seen = np.concatenate([observe(c, X, 1.0, rng) for c in cams], axis=1)
            errors.append(_stereo_errors(setup, setup.t_psom(cams, 1.0, rng), X, U_seen,
                                         U_seen))
            targets.append(X)
        target = np.concatenate(targets)
        for direction in _STEREO_VARIED:
            delta = np.concatenate([e[direction] for e in errors])
            values.setdefault((direction, "mean"), []).append(
                np.linalg.norm(delta, axis=1).mean())
            values.setdefault((direction, "NRMS"), []).append(nrms(target + delta, target))
    for key, value in ours.items():
        setattr(setup, key, value)
    for direction, what, unit in directions:
        if direction not in _STEREO_VARIED:
            continue
        for k, kind in enumerate(("mean", "NRMS")):
            add_range(res, "directly trained T-PSOM, +-1 pixel noise, camera set-ups (distance, "
                      "height, azimuths, focal length)", f"{what} ({kind})",
                      book[("direct", direction)][k], values[(direction, kind)],
                      unit if kind == "mean" else "")
    res.notes.append(
        "Set-up rows ('camera set-ups'): the directly trained T-PSOM with +-1 pixel noise "
        "rerun for stereo geometries the book does not give, one field of StereoSetup changed "
        "at a time: camera distance 1000 / 1600 mm, height 300 / 800 mm, azimuths +-30 / +-60 "
        "deg, focal length 600 / 1200 pixel, and ours (the work-space size, which sets the "
        "joint-angle interpolation error of u -> theta, is left at ours: each size needs its "
        "own inverse kinematics of the lattice, seconds per size); "
        f"{n_setups} random camera pairs x {n_points} points each "
        f"({'quick: the first three set-ups' if ctx.quick else 'fewer than the main rows'}).")


def _stereo_baseline_errors(setup: StereoSetup, fits: dict, name: str, X: np.ndarray,
                            truth: np.ndarray) -> dict[str, NDArray[np.float64] | None]:
    """Error vectors of one baseline in the three directions (None where it did not apply)."""
    theta = fits["ut"].get(name)
    return {"ux": _minus(fits["ux"].get(name), X), "xu": _minus(fits["xu"].get(name), truth),
            "ut": None if theta is None else setup.position(theta) - X}
