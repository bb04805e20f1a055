"""Tables 8.2 and 8.3 (and Fig. 8.7): inverse Puma 560 kinematics with a PSOM (Sect. 8.2).

The PSOM (and the L-PSOM of Table 8.3's last rows) is built from the forward kinematics
on a joint-angle grid, then asked for the angles of random goal poses; the error is the
deviation of the pose attained by the true forward kinematics of those angles from the goal.

NRMS of a vector quantity v over the test set is RMS|Delta v| / RMS|v - mean v|
(see `psom.baselines.nrms`).

Beside each PSOM, the baselines of `psom.baselines` are trained on exactly its
grid samples, inverted (pose -> angles), and scored the same way.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..baselines import baseline_predictions, nrms, spread
from .._local import LocalPSOM
from .._manifold import PSOM
from .._search import Completion
from ..tasks import puma
from ..tasks.puma import PumaProblem
from . import Context, Result, experiment
from ._common import plt_or_none, rng

#: s* may leave the node box by this fraction of each axis' node span. The test points
#: fill the sampled range, which reaches 1/cos(pi/2n) - 1 (7.7 % for n = 3) of the
#: half-span beyond the outer Chebyshev nodes; 10 % covers that with some slack.
MARGIN = 0.1
#: Goal positions scaled by this factor (from the base) lie beyond the arm's reach.
OUT_OF_REACH = 3.0
#: Starts for the multi-start check: the 5 nearest nodes.
N_STARTS = 5
#: A position error above this is a gross failure: far above the approximation error of
#: a 3^6 PSOM (at most about 50 mm here), below the 130-250 mm of a wrong minimum.
GROSS_MM = 100.0
#: Baselines of the inverse rows. RGI needs inputs on a grid, which only the forward
#: direction (angles -> pose) has; it gets the forward rows instead.
INVERSE_BASELINES = ("RBF", "GP", "MLP")

_FGL_NOTE = ("Puma 560 with the Fu, Gonzalez & Lee (1987) DH parameters (psom.kinematics."
             "puma560('fgl')); with Corke's Puma560 set the book's joint ranges put the wrist "
             "almost over the base axis and the numbers do not compare.")
_NRMS_NOTE = "NRMS = RMS |error vector| / RMS |goal - mean goal| over the test set."
_MARGIN_NOTE = (f"search margin {MARGIN} (s* may leave the node box by 10% of the node span, "
                "needed by Chebyshev PSOMs whose outer nodes lie inside the test range); "
                "'extrapolated' counts queries that used it.")
_BASELINE_NOTE = ("'<grid> samples, RBF/GP/MLP' rows: psom.baselines fitted to exactly that "
                  "PSOM's grid samples inverted (pose -> angles; inputs and outputs "
                  "standardised), scored like the PSOM after the true forward kinematics. RBF: "
                  "thin-plate spline; GP: anisotropic RBF kernel, fitted length scales; MLP: one "
                  "tanh layer of 50 (the book's Table 8.1 size), L-BFGS, fixed seed. RGI needs "
                  "inputs on a grid, which the inverse map lacks; the 'forward' rows compare it "
                  "with the PSOM's own forward map w(q) on the same grid (RGI cubic from 4 nodes "
                  "per axis, linear at 3). --quick runs the RBF baseline only.")


def _baselines(ctx: Context, model: PSOM, problem: PumaProblem, X: NDArray[np.float64],
               **options: Any) -> dict[str, NDArray[np.float64]]:
    """Angles for the goal poses of ``X`` (B, d) from each baseline, trained pose -> angles
    on the PSOM's own samples."""
    samples = model.weights.reshape(-1, model.d)
    k = problem.dof
    methods = ("RBF",) if ctx.quick else INVERSE_BASELINES
    return baseline_predictions(samples[:, k:], samples[:, :k], X[:, k:], seed=ctx.seed,
                                methods=methods, **options)


def _add_position_rows(res: Result, label: str, problem: PumaProblem,
                       q_pred: NDArray[np.float64], X: NDArray[np.float64],
                       book: Sequence[float | None] = (None, None)) -> None:
    """Table 8.3's quantities for predicted angles (B, 3): mean, NRMS, max position error."""
    goal = X[:, -3:]
    delta = problem.deviations(q_pred, X)["position"]
    err = np.linalg.norm(delta, axis=1)
    res.add(label, "mean position error", book[0], err.mean(), "mm")
    res.add(label, "NRMS", book[1], nrms(goal + delta, goal))
    res.add(label, "max position error", None, err.max(), "mm")


def _add_pose_rows(res: Result, label: str, problem: PumaProblem, q_pred: NDArray[np.float64],
                   X: NDArray[np.float64], book: Sequence[float | None] = (None,) * 6
                   ) -> tuple[dict[str, NDArray[np.float64]], NDArray[np.float64]]:
    """Table 8.2's quantities for predicted angles (B, 6): mean and NRMS deviation of
    position, approach and normal, max position error, gross failures.

    Returns the deviations (see ``PumaProblem.deviations``) and the position errors (B,).
    """
    dev = problem.deviations(q_pred, X)
    for i, key in enumerate(("position", "approach", "normal")):
        goal = X[:, 6 + 3 * i:9 + 3 * i]
        res.add(label, f"mean {key} deviation", book[2 * i],
                np.linalg.norm(dev[key], axis=1).mean(), "mm" if key == "position" else "")
        res.add(label, f"{key} NRMS", book[2 * i + 1], nrms(goal + dev[key], goal))
    err = np.linalg.norm(dev["position"], axis=1)
    res.add(label, "max position error", None, err.max(), "mm")
    res.add(label, f"gross failures (error > {GROSS_MM:g} mm)", None, np.mean(err > GROSS_MM),
            "fraction")
    return dev, err


def _add_success_rows(res: Result, label: str, model: PSOM, X: NDArray[np.float64],
                      position: slice, out: Completion | None = None) -> None:
    """Matched fraction and residuals of the test queries, and of the same queries with
    their goal positions moved 3x as far from the base (out of the arm's reach)."""
    out = model.complete(X, margin=MARGIN) if out is None else out
    far = X.copy()
    far[:, position] *= OUT_OF_REACH
    away = model.complete(far, margin=MARGIN)
    res.add(label, "success", None, out.success.mean(), "fraction")
    res.add(label, "residual, 99.9th percentile", None, np.quantile(out.residual, 0.999))
    res.add(label, f"success, targets {OUT_OF_REACH:g}x out of reach", None,
            away.success.mean(), "fraction")
    res.add(label, f"residual, targets {OUT_OF_REACH:g}x out of reach, minimum", None,
            away.residual.min())


def _add_forward_rows(res: Result, label: str, model: PSOM, problem: PumaProblem,
                      q: NDArray[np.float64]) -> None:
    """Forward direction q -> r on the same grid: the PSOM's w(q) beside RGI."""
    samples = model.weights.reshape(-1, model.d)
    k = problem.dof
    truth = problem.features(q)[:, :3]
    psom_r = model(q)[:, k:k + 3]
    rgi_r = baseline_predictions(samples[:, :k], samples[:, k:k + 3], q, grid=model.nodes,
                                 methods=("RGI",))["RGI"]
    for name, r in ((label, psom_r), (f"{label} samples, RGI", rgi_r)):
        res.add(name, "forward q -> r: mean position error", None,
                np.linalg.norm(r - truth, axis=1).mean(), "mm")


@experiment("table-8.3", section="8.2", title="3-DOF inverse Puma kinematics (PSOM, C-PSOM)")
def table_8_3(ctx: Context) -> Result:
    book = {(3, "equidistant"): (17, 0.041), (3, "chebyshev"): (11, 0.027),
            (4, "equidistant"): (2.4, 0.0061), (4, "chebyshev"): (1.7, 0.0042),
            (5, "equidistant"): (0.11, 0.00027), (5, "chebyshev"): (0.091, 0.00023)}
    n_test = 50 if ctx.quick else 500
    res = Result()
    problem = puma.puma_problem(3)
    q_test = problem.sample_angles(n_test, rng(ctx, 83))
    X = problem.queries(q_test)
    means = {}
    for (n, spacing), values in book.items():
        model = problem.build(n, spacing)
        out = model.complete(X, margin=MARGIN)
        label = f"{n}x{n}x{n} {'C-PSOM' if spacing == 'chebyshev' else 'PSOM'}"
        _add_position_rows(res, label, problem, problem.angles(out.x), X, values)
        means[n, spacing] = problem.position_error(problem.angles(out.x), X).mean()
        res.add(label, "converged", None, out.converged.mean(), "fraction")
        res.add(label, "extrapolated", None, out.extrapolated.mean(), "fraction")
        _add_success_rows(res, label, model, X, slice(-3, None))
        for name, q_pred in _baselines(ctx, model, problem, X).items():
            _add_position_rows(res, f"{label} samples, {name}", problem, q_pred, X)
        _add_forward_rows(res, label, model, problem, q_test)
    _add_smoothness_rows(res, book, means)
    res.notes += [
        (f"{n_test} random test points, joint angles uniform in the book's ranges, wrist fixed "
         "at mid range (0, -45, 90) deg, l_z = 0; inputs (rx, ry, rz), outputs (q1, q2, q3); "
         "the same test set for every row."),
        _FGL_NOTE, _NRMS_NOTE, _MARGIN_NOTE, _BASELINE_NOTE,
        (f"RMS |goal - mean goal| of this test set: {spread(X[:, 3:]):.0f} mm; the book's "
         "mean / NRMS ratios in this table are 390-415 mm, so its NRMS here may be mean error "
         "/ spread rather than RMS error / spread (Table 8.2 fits the RMS form)."),
        ("forward rows: with 4 nodes per axis RGI's not-a-knot cubic spline is the cubic "
         "Lagrange polynomial, i.e. the PSOM's own w(q), and the two agree; at 3 nodes RGI is "
         "linear, at 5 piecewise cubic, and the PSOM's higher-degree polynomial is better."),
        "the L-PSOM rows of the table are not part of this experiment (see table-8.3-local).",
        _FOUR_NODE_NOTE]
    return res


def _add_smoothness_rows(res: Result, book: Mapping[tuple[int, str], tuple[float, ...]],
                         means: Mapping[tuple[int, str], float]) -> None:
    """How far the 4^3 mean error lies above the log-linear interpolation of the 3^3 and
    5^3 rows, in the book's numbers and in ours: the book's 4^3 rows are off ours while
    its 3^3 and 5^3 rows agree, and this ratio shows the kink is in the book's own table."""
    def ratio(mean: Mapping[tuple[int, str], float], spacing: str) -> float:
        return mean[4, spacing] / np.sqrt(mean[3, spacing] * mean[5, spacing])

    book_means = {key: values[0] for key, values in book.items()}
    for spacing, name in (("equidistant", "PSOM"), ("chebyshev", "C-PSOM")):
        res.add(f"4x4x4 {name}", "mean error / sqrt(3^3 mean * 5^3 mean)",
                ratio(book_means, spacing), ratio(means, spacing))


_FOUR_NODE_NOTE = (
    "4x4x4 rows: ours are about 2/3 of the book's (both spacings) while the 3^3 and 5^3 rows "
    "agree. With 3 position inputs and 3 unknown angles the completion is an exact solve, so "
    "the error is the manifold's interpolation error alone (all queries converge; the search "
    "margin and the Eq. 5.2 start shift do not change these rows). Checked during development "
    "and ruled out, since each moves all rows alike or moves the 4^3 rows the wrong way: "
    "equidistant (index) node coordinates over Chebyshev samples and the converse; a tool of "
    "l_z = 200 mm with the wrist at mid range or at 0; a3 = +20.32 mm (Paul's sign); test "
    "points on a border-inclusive grid, at cell centres or in the central 80 % of the range; "
    "theta2 over 90 instead of 80 deg; 200-point test sets. The 'mean error / sqrt(...)' rows "
    "show that the book's 4^3 rows lie well above the log-linear interpolation of its own 3^3 "
    "and 5^3 rows, while ours follow it: no stated set-up choice found explains the book's "
    "4^3 rows.")


#: Window of the L-PSOM rows of Table 8.3: 3 nodes per axis out of the full grid.
LOCAL_SUBGRID = 3


@experiment("table-8.3-local", section="8.2",
            title="3-DOF inverse Puma kinematics, L-PSOM rows of Table 8.3")
def table_8_3_local(ctx: Context) -> Result:
    book = {4: (6.7, 0.041), 5: (2.4, 0.0059), 7: (1.3, 0.018)}
    if ctx.quick:
        book = {4: book[4]}
    n_test = 50 if ctx.quick else 500
    res = Result()
    problem = puma.puma_problem(3)
    X = problem.queries(problem.sample_angles(n_test, rng(ctx, 83)))
    sub = LOCAL_SUBGRID
    for n, values in book.items():
        full = problem.build(n)
        model = LocalPSOM(full.weights, full.nodes, subgrid=sub, names=full.names)
        out = model.complete(X, margin=MARGIN)
        label = f"{sub}x{sub}x{sub} L-PSOM of {n}x{n}x{n}"
        _add_position_rows(res, label, problem, problem.angles(out.x), X, values)
        res.add(label, "converged", None, out.converged.mean(), "fraction")
        # The L-PSOM's samples are the full grid's: the baselines learn pose -> angles from them.
        for name, q_pred in _baselines(ctx, full, problem, X).items():
            _add_position_rows(res, f"{n}x{n}x{n} samples, {name}", problem, q_pred, X)
    res.notes += [
        (f"{n_test} random test points (joint angles uniform in the book's ranges, wrist at mid "
         "range, l_z = 0, FGL parameters), the same seed as table-8.3; border-inclusive "
         "equidistant samples; centred 3x3x3 window on the nearest node (Fig. 6.4a)."),
        ("NRMS = RMS |error| / RMS |goal - mean goal|; the book's NRMS column is not "
         "consistent with its mean errors for these rows (e.g. 1.3 mm with NRMS 0.018, "
         "6.7 mm with 0.041), so compare the mean errors."),
        _BASELINE_NOTE.split(" RGI needs")[0] + " (RGI cannot learn the inverse map from "
        "scattered poses.)" + (" --quick runs the RBF baseline only." if ctx.quick else ""),
    ]
    return res


@experiment("table-8.2", section="8.2", title="6-DOF inverse Puma kinematics, 3^6 PSOM in 15-D",
            plots="fig-8.7")
def table_8_2(ctx: Context) -> Result:
    book = {(0, "equidistant"): (19, 0.055, 0.035, 0.055, 0.034, 0.057),
            (200, "equidistant"): (23, 0.053, 0.035, 0.055, 0.034, 0.057),
            (0, "chebyshev"): (12, 0.033, 0.022, 0.035, 0.020, 0.035),
            (200, "chebyshev"): (14, 0.034, 0.022, 0.035, 0.021, 0.035)}
    n_test = 50 if ctx.quick else 1000
    res = Result()
    q_test = puma.puma_problem(6).sample_angles(n_test, rng(ctx, 82))
    figure_data = None
    for (lz, spacing), values in book.items():
        model, problem = puma.inverse_6dof_problem(3, spacing, tool_lz=float(lz))
        X = problem.queries(q_test)
        out = model.complete(X, margin=MARGIN)
        label = f"l_z={lz} {'Chebyshev' if spacing == 'chebyshev' else 'bounded'}"
        dev, err = _add_pose_rows(res, label, problem, problem.angles(out.x), X, values)
        res.add(label, "converged", None, out.converged.mean(), "fraction")
        res.add(label, "extrapolated", None, out.extrapolated.mean(), "fraction")
        _add_success_rows(res, label, model, X, slice(6, 9), out)
        best, costs = puma.best_of_starts(model, X, N_STARTS, margin=MARGIN)
        res.add(label, f"better minimum from {N_STARTS} nearest starts (cost < 1/2)", None,
                np.mean(costs.min(axis=0) < 0.5 * costs[0]), "fraction")
        err_best = problem.position_error(problem.angles(best.x), X)
        res.add(label, f"mean position error, best of {N_STARTS} starts", None,
                err_best.mean(), "mm")
        plain = model.complete(X, margin=MARGIN, border_shift=False)
        err_plain = problem.position_error(problem.angles(plain.x), X)
        res.add(label, "mean position error, start not shifted (no Eq. 5.2)", None,
                err_plain.mean(), "mm")
        res.add(label, f"gross failures (error > {GROSS_MM:g} mm), not shifted", None,
                np.mean(err_plain > GROSS_MM), "fraction")
        res.add(label, "max position error, not shifted", None, err_plain.max(), "mm")
        # A single GP optimiser run: each is a 729-sample fit of half a minute.
        for name, q_pred in _baselines(ctx, model, problem, X, gp_restarts=0).items():
            _add_pose_rows(res, f"{label} samples, {name}", problem, q_pred, X)
        _add_forward_rows(res, label, model, problem, q_test)
        if (lz, spacing) == (0, "chebyshev"):
            figure_data = (problem, X[:, 6:9], err, dev["position"])
    res.notes += [
        (f"{n_test} random test poses (the book used 200), joint angles uniform in the book's "
         "ranges; inputs r + a + n (9 of 15 components, default metric Eq. 8.3), outputs "
         "q1..q6; the same joint angles for every row."),
        _FGL_NOTE, _NRMS_NOTE, _MARGIN_NOTE,
        _BASELINE_NOTE + " The GP here runs its optimiser once (no restarts): one 729-sample "
        "fit takes half a minute.",
        ("the bounded grid puts 243 of its 729 samples at theta5 = 0 (the end of the "
         "[-90, 0] deg range), the wrist singularity where the pose fixes only theta4 + "
         "theta6: 108 samples repeat another sample's pose with other angles (621 distinct "
         "poses). The PSOM keeps them apart by their lattice position; for the regressors "
         "trained pose -> angles they are contradictory targets at one input, which the "
         "interpolating RBF is forced through (its orientation deviations on bounded samples "
         "are 10x those on Chebyshev samples). The Chebyshev nodes avoid theta5 = 0 (729 "
         "distinct poses)."),
        ("start: the nearest node in the input metric, shifted inward on the lattice border "
         "(Eq. 5.2); the 'not shifted' rows start at that node itself, to show how often such "
         "a start ends in a wrong local minimum (gross failures)."),
        ("'better minimum' marks queries where one of the 5 nearest starts reaches less than "
         "half the cost; they lie near the theta5 = 0 wrist singularity (border of the range), "
         "where only theta4 + theta6 is determined; both minima keep the error within the usual "
         "approximation error (compare 'best of 5 starts').")]
    plt = plt_or_none(ctx)
    if plt is not None and figure_data is not None:
        _figure_8_7(ctx, res, plt, *figure_data)
    return res


def _figure_8_7(ctx: Context, res: Result, plt: ModuleType, problem: PumaProblem,
                goal: NDArray[np.float64], err: NDArray[np.float64],
                delta: NDArray[np.float64]) -> None:
    """Fig. 8.7: test positions with their deviations (double size) and the arm at mid range."""
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    tips = goal + 2.0 * delta
    for g, t in zip(goal, tips):
        ax.plot(*np.stack([g, t]).T, color="tab:red", lw=0.8)
    sc = ax.scatter(*goal.T, c=err, s=6, cmap="viridis")
    mid = problem.ranges.mean(axis=1)
    joints = 1000.0 * problem.chain.frames(mid)[:, :3, 3]
    ax.plot(*joints.T, "-o", color="0.3", lw=3, ms=4, label="arm at mid range")
    ax.set_box_aspect(np.ptp(np.vstack([goal, joints]), axis=0))
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")
    ax.set_title("Position deviations (x2), 3^6 C-PSOM, l_z = 0")
    fig.colorbar(sc, ax=ax, shrink=0.6, label="|Δr| [mm]")
    ax.legend(loc="upper left")
    ctx.savefig(fig, "fig-8.7", res)
