"""Sect. 8.4 (Fig. 8.10-8.11): resolving the Puma's redundancy by cost-function modulation.

A 3^6 PSOM of the 6-DOF Puma, augmented with the six discomfort components
c_j(theta_j) of Fig. 8.9, is asked for a configuration with only the tool
position given. From a configuration near the joint limits, the auxiliary
discomfort goals (ratio 0:0.04:0.06:1:1:0.04, initially 0.5% of the position
weights, decaying to 0) move the arm to a configuration with more mobility
reserve; the final stage uses the position weights alone.
"""

from __future__ import annotations

from types import ModuleType

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..modulation import WeightSchedule, augment, complete_modulated, discomfort
from ..tasks import puma
from ..tasks.puma import PumaProblem
from . import Context, Result, experiment
from ._common import plt_or_none, rng

RATIO = np.array([0.0, 0.04, 0.06, 1.0, 1.0, 0.04])
FRACTION = 0.005
#: Start configurations, as fractions of each joint range (near the limits).
STARTS = np.array([[0.5, 0.7, 0.3, 0.9, 0.1, 0.5], [0.3, 0.8, 0.2, 0.05, 0.9, 0.2],
                   [0.5, 0.5, 0.5, 0.95, 0.95, 0.5], [0.7, 0.2, 0.8, 0.1, 0.1, 0.9]])


@experiment("sect-8.4", section="8.4", title="Puma redundancy resolution: discomfort, lazy robot",
            plots="fig-8.11")
def sect_8_4(ctx: Context) -> Result:
    lz = 200.0
    model, problem = puma.inverse_6dof_problem(3, "chebyshev", tool_lz=lz)
    lo, hi = problem.ranges[:, 0], problem.ranges[:, 1]
    aux = {f"c{j + 1}": (lambda w, j=j: discomfort(w[:, j], lo[j], hi[j])) for j in range(6)}
    aug = augment(model, aux)
    pos = slice(6, 9)
    c_cols = slice(15, 21)
    q_config = lo + (hi - lo) * (STARTS[:1] if ctx.quick else STARTS)
    goal = problem.features(q_config)[:, :3]
    B = len(q_config)
    X = np.full((B, aug.d), np.nan)
    X[:, pos], X[:, c_cols] = goal, 0.0
    P = np.zeros(aug.d)
    P[pos] = aug.metric_weights[pos]
    q = np.zeros(aug.d)
    q[c_cols] = FRACTION * RATIO * aug.metric_weights[c_cols]
    schedule = WeightSchedule.geometric(8)
    # As in the book, the start is already a solution for the goal position on the manifold.
    plain = aug.complete(X, P, s0=q_config, margin=0.1)
    q_start = plain.x[:, :6]
    out, path = complete_modulated(aug, X, P, auxiliary=q, schedule=schedule, s0=q_start,
                                   return_path=True, margin=0.1)
    q_end = out.x[:, :6]
    before = (RATIO * discomfort(q_start, lo, hi)).sum(axis=1)
    after = (RATIO * discomfort(q_end, lo, hi)).sum(axis=1)
    err_start = _position_error(problem, q_start, goal)
    err = _position_error(problem, q_end, goal)
    residual = np.linalg.norm(aug(q_end, [6, 7, 8]) - goal, axis=1)
    moved = np.linalg.norm(problem.features(q_end)[:, :3] - problem.features(q_start)[:, :3],
                           axis=1)
    res = Result()
    for b in range(B):
        label = f"start {b + 1}"
        rows = [("weighted discomfort before", before[b], ""),
                ("weighted discomfort after", after[b], ""),
                ("position error before (true FK)", err_start[b], "mm"),
                ("position error after (true FK)", err[b], "mm"),
                ("true tool point moved, start to end", moved[b], "mm"),
                ("PSOM position residual after", residual[b], "mm"),
                ("max joint change", np.degrees(np.abs(q_end[b] - q_start[b]).max()), "deg")]
        for quantity, value, unit in rows:
            res.add(label, quantity, None, value, unit)
    res.add("all starts", "converged", None, out.converged.mean(), "fraction")
    res.add("all starts", "mean iterations (all stages)", None, out.iterations.mean())

    # The lazy robot: from the current s*, a nearby goal is reached with small joint motion.
    gen = rng(ctx, 84)
    n_lazy = 10 if ctx.quick else 100
    q_cur = problem.sample_angles(n_lazy, gen)
    q_next = np.clip(q_cur + np.radians(5.0) * gen.standard_normal(q_cur.shape), lo, hi)
    Xl = np.full((n_lazy, aug.d), np.nan)
    Xl[:, pos] = problem.features(q_next)[:, :3]
    lazy = aug.complete(Xl, s0=q_cur, margin=0.1)
    fresh = aug.complete(Xl, margin=0.1)
    move_lazy = np.degrees(np.linalg.norm(lazy.x[:, :6] - q_cur, axis=1))
    move_fresh = np.degrees(np.linalg.norm(fresh.x[:, :6] - q_cur, axis=1))
    res.add("lazy robot (start at current s*)", "mean joint motion |dq|", None,
            move_lazy.mean(), "deg")
    res.add("nearest-node start", "mean joint motion |dq|", None, move_fresh.mean(), "deg")
    res.add("lazy robot (start at current s*)", "mean position error (true FK)", None,
            _position_error(problem, lazy.x[:, :6], Xl[:, pos]).mean(), "mm")
    res.notes += [
        f"3^6 Chebyshev-sampled PSOM of the FGL Puma, tool l_z = {lz:g} mm (with l_z = 0 the "
        "wrist joints do not move the tool point, so only they would change), embedding "
        "augmented with c_1..c_6 (21-D); inputs: position r only.",
        f"auxiliary weights {FRACTION:g} x ratio {RATIO.tolist()} x Eq. 8.3 weights, schedule "
        f"{list(schedule.factors)} over warm-started stages (3 LM steps each), the last stage "
        "with position weights only; margin 0.1.",
        "start: a configuration near the joint limits, completed once for its own position "
        "(so it solves the goal on the PSOM manifold, as in the book); weighted discomfort = "
        "sum_j ratio_j c_j(theta_j) of the joint angles; the true-FK position errors are the "
        "3^6 PSOM's approximation error (about 10 mm, Table 8.2), the PSOM residual is the "
        "distance of w_r(s*) from the goal.",
        f"lazy robot: {n_lazy} random current configurations, goals 5 deg (normal per joint) "
        "away; |dq| = joint distance between current and completed configuration.",
    ]
    plt = plt_or_none(ctx)
    if plt is not None:
        _plot(ctx, res, plt, problem, path[:, 0])
    return res


def _position_error(problem: PumaProblem, q: ArrayLike,
                    goal: NDArray[np.float64]) -> NDArray[np.float64]:
    """|r(q) - goal| in mm after the true forward kinematics, shape (B,)."""
    return np.linalg.norm(problem.features(q)[:, :3] - goal, axis=1)


def _plot(ctx: Context, res: Result, plt: ModuleType, problem: PumaProblem,
          qs: NDArray[np.float64]) -> None:
    """Fig. 8.11d: the arm at every stage, equal axes, plus the joint angles per stage."""
    frames = problem.chain.frames(problem.full_angles(qs))  # (T, links + 2, 4, 4)
    pts = 1000.0 * frames[..., :3, 3]
    colours = plt.cm.viridis(np.linspace(0.0, 1.0, len(pts)))
    fig = plt.figure(figsize=(12, 5.5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    for t, (arm, c) in enumerate(zip(pts, colours)):
        label = "start" if t == 0 else ("end" if t == len(pts) - 1 else None)
        ax.plot(*arm.T, "-", color=c, lw=3 if label else 1.2, alpha=1.0 if label else 0.7,
                label=label)
        ax.plot(*arm[1:-1].T, "o", color=c, ms=4)
    ax.plot(*pts[:, -1].T, "*", color="tab:red", ms=12, label="tool centre point")
    # Equal scale on all axes: a cube around the drawn points.
    centre = 0.5 * (pts.reshape(-1, 3).max(axis=0) + pts.reshape(-1, 3).min(axis=0))
    half = 0.5 * np.ptp(pts.reshape(-1, 3), axis=0).max()
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
        setter(c - half, c + half)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=20, azim=-60)
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")
    ax.legend(loc="upper left", fontsize="small")
    ax.set_title("arm at each stage (colour: stage, dark = start)")
    sm = plt.cm.ScalarMappable(cmap="viridis", norm=plt.Normalize(0, len(pts) - 1))
    fig.colorbar(sm, ax=ax, shrink=0.6, pad=0.12, label="stage (0 = start)")
    bx = fig.add_subplot(1, 2, 2)
    stages = np.arange(len(qs))
    for j in range(qs.shape[1]):
        bx.plot(stages, np.degrees(qs[:, j]), "o-", label=f"theta{j + 1}")
    bx.set_xlabel("stage (0 = start; the last stage uses the position weights only)")
    bx.set_ylabel("joint angle [deg]")
    tcp = np.linalg.norm(pts[:, -1] - pts[0, -1], axis=1).max()
    bx.set_title(f"joint angles per stage (true tool point moves <= {tcp:.1f} mm)")
    bx.grid(True, alpha=0.3)
    bx.legend(fontsize="small", ncol=3)
    fig.suptitle("Sect. 8.4 / Fig. 8.11: discomfort-modulated redundancy resolution, start 1")
    ctx.savefig(fig, "fig-8.11", res)
