"""Reproductions of the learning experiments.

Fig. 4.8 and 4.9 (Sect. 4.4), 5.5 (Sect. 5.2) and 8.8 (Sect. 8.3).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._fitting import fit
from .._manifold import PSOM
from ..tasks.barrel import barrel, barrel_grid, barrel_samples
from ..tasks.puma import PumaProblem, puma_problem
from . import Context, Result, experiment
from ._common import add_range, plt_or_none

_GRID = np.linspace(-1.0, 1.0, 101)


def _parabola_curve(model: PSOM) -> NDArray[np.float64]:
    """Completion x1 -> x2 of a 1-D PSOM on a grid of x1 in [-1, 1]."""
    q = np.stack([_GRID, np.full_like(_GRID, np.nan)], axis=1)
    return model.complete(q, metric=[1.0, 0.0]).x[:, 1]


@experiment("fig-4.8", section="4.4", title="Eq. 4.14: a three-node PSOM learns x2 = x1^2 + noise",
            plots=True)
def fig_4_8(ctx: Context) -> Result:
    res = Result()
    rng = np.random.default_rng(ctx.seed)
    steps = 300
    x1 = rng.uniform(-1.0, 1.0, steps)
    X = np.stack([x1, x1 ** 2 + rng.normal(0.0, 0.15, steps)], axis=1)
    # Outputs learned from scratch: the input x1 spans the lattice, x2 starts at zero.
    start = PSOM([[-1.0, 0.0], [0.0, 0.0], [1.0, 0.0]])
    model = PSOM(start.weights)
    before = _parabola_curve(model)
    out = model.adapt(X, [1.0, 0.0], rate=np.linspace(0.8, 0.1, steps)[:, None])
    after = _parabola_curve(model)
    best = fit(X[:, :1], X, (3,), nodes=[np.array([-1.0, 0.0, 1.0])])
    rms = lambda c: float(np.sqrt(np.mean((c - _GRID ** 2) ** 2)))  # noqa: E731
    res.add("before learning", "RMS deviation of M from x1^2", None, rms(before))
    res.add("after 300 steps (eps 0.8 -> 0.1)", "RMS deviation of M from x1^2", None, rms(after))
    res.add("least-squares fit, same 300 samples", "RMS deviation of M from x1^2", None,
            rms(_parabola_curve(best)))
    for a, w in zip((-1, 0, 1), model.weights):
        res.add(f"w_a, node {a:+d}", "x2 component (true x1^2)", None, float(w[1]))
    res.add("last 50 steps", "mean on-line error |x - w(s*)|", None, float(out.error[-50:].mean()))
    res.notes.append("The book shows the curve before and after learning but gives no numbers; "
                     "the start map here has all outputs at zero (learning from scratch). The "
                     "caption names Eq. 3.10, the text Eq. 4.14; Eq. 4.14 is used.")
    plt = plt_or_none(ctx)
    if plt:
        from ..plot import lattice

        fig, ax = plt.subplots(figsize=(5, 4))
        ax.plot(X[:, 0], X[:, 1], "+", color="0.6", label="training examples")
        lattice(start, [0, 1], ax, ls="--", color="C0", lw=1.5, label="M before",
                node_style={"marker": "*", "ms": 10})
        lattice(model, [0, 1], ax, color="C1", lw=1.5, label="M after 300 steps",
                node_style={"marker": "*", "ms": 10, "color": "r", "label": "w_a"})
        ax.set_xlabel("x1"), ax.set_ylabel("x2"), ax.legend()
        ctx.savefig(fig, "fig-4.8", res)
    return res


@experiment("fig-4.9", section="4.4",
            title="Eq. 4.15 distorts a correct parabola (Eq. 4.14 keeps it)", plots=True)
def fig_4_9(ctx: Context) -> Result:
    res = Result()
    rng = np.random.default_rng(ctx.seed)
    epochs, per_epoch = (4 if ctx.quick else 8), 25
    x1 = rng.uniform(-1.0, 1.0, epochs * per_epoch)
    X = np.stack([x1, x1 ** 2], axis=1)
    curves = {}
    for rule in ("ritter", "walter"):
        model = PSOM([[-1.0, 1.0], [0.0, 0.0], [1.0, 1.0]])
        curves[rule] = [model(_GRID[:, None])]
        for e in range(epochs):
            model.adapt(X[e * per_epoch:(e + 1) * per_epoch], [1.0, 0.0], rate=0.15, rule=rule)
            curves[rule].append(model(_GRID[:, None]))
            dev = float(np.max(np.abs(_parabola_curve(model) - _GRID ** 2)))
            if rule == "ritter" or e == epochs - 1:
                res.add(f"Eq. {'4.15' if rule == 'ritter' else '4.14'}, epoch {e + 1}",
                        "max |x2(x1) - x1^2| over x1 in [-1, 1]", None, dev)
        res.add(f"Eq. {'4.15' if rule == 'ritter' else '4.14'}, after {epochs} epochs",
                "|w_2(s=-1) - w_2(s=+1)| (asymmetry)", None,
                float(abs(model.weights[0, 1] - model.weights[2, 1])))
    res.notes.append("Epochs of 25 uniformly sampled, noise-free examples, eps = 0.15, input x1; "
                     "the book shows the distortion only as curves.")
    plt = plt_or_none(ctx)
    if plt:
        fig, axes = plt.subplots(1, 2, figsize=(9, 4), sharey=True)
        for ax, rule in zip(axes, ("ritter", "walter")):
            for e, c in enumerate(curves[rule]):
                ax.plot(c[:, 0], c[:, 1] + 0.3 * e, color=plt.cm.viridis(e / len(curves[rule])))
            ax.set_title(f"Eq. {'4.15' if rule == 'ritter' else '4.14'} (curves shifted per epoch)")
            ax.set_xlabel("w1(s)")
        axes[0].set_ylabel("w2(s) + 0.3 epoch")
        ctx.savefig(fig, "fig-4.9", res)
    return res


@experiment("fig-5.5", section="5.2", title="Jittery barrel: direct construction versus psom.fit",
            plots=True)
def fig_5_5(ctx: Context) -> Result:
    res = Result()
    jitter = 0.25
    seeds = 2 if ctx.quick else 10
    rng = np.random.default_rng(ctx.seed)
    xin = rng.uniform(-1.0, 1.0, (200 if ctx.quick else 2000, 3))
    target = barrel(xin)
    query = np.hstack([xin, np.full_like(xin, np.nan)])
    W, nodes = barrel_grid((3, 3, 3))

    def error(model: PSOM) -> NDArray[np.float64]:
        out = model.complete(query).x[:, 3:]
        return np.linalg.norm(out - target, axis=1)

    regular = error(PSOM(W, nodes))
    errs: dict[str, list[NDArray[np.float64]]] = {"direct": [], "fit": [], "fit 5^3 samples": []}
    for k in range(seeds):
        _, X = barrel_samples((3, 3, 3), jitter, random_state=ctx.seed + 1 + k)
        errs["direct"].append(error(PSOM(X, nodes)))
        errs["fit"].append(error(fit(X[..., :3].reshape(-1, 3), X.reshape(-1, 6), (3, 3, 3),
                                     nodes)))
        _, X5 = barrel_samples((5, 5, 5), jitter, random_state=ctx.seed + 100 + k)
        errs["fit 5^3 samples"].append(error(fit(X5[..., :3].reshape(-1, 3), X5.reshape(-1, 6),
                                                 (3, 3, 3), nodes)))
    res.add("regular 3x3x3 grid", "mean |dx456|", None, float(regular.mean()))
    res.add(f"jittered ({jitter} spacing), direct assignment", "mean |dx456|", None,
            float(np.mean(errs["direct"])))
    res.add(f"jittered ({jitter} spacing), psom.fit on 27 samples", "mean |dx456|", None,
            float(np.mean(errs["fit"])))
    res.add(f"jittered ({jitter} spacing), psom.fit on 125 samples", "mean |dx456|", None,
            float(np.mean(errs["fit 5^3 samples"])))
    res.add("jittered, direct assignment", "max |dx456|", None, float(np.max(errs["direct"])))
    res.add("jittered, psom.fit on 27 samples", "max |dx456|", None, float(np.max(errs["fit"])))
    res.notes.append(f"The book shows Fig. 5.5 without numbers or the jitter amplitude; here each "
                     f"sample is shifted uniformly by up to {jitter} of the node spacing per axis, "
                     f"{seeds} jitter draws, test points uniform in [-1, 1]^3 (x1..x3 -> x4..x6). "
                     "Direct assignment puts each jittered sample on its nominal node; psom.fit "
                     "uses the measured positions as parameter locations.")
    plt = plt_or_none(ctx)
    if plt:
        _, X = barrel_samples((3, 3, 3), jitter, random_state=ctx.seed + 1)
        direct = PSOM(X, nodes)
        fig = plt.figure(figsize=(10, 4))
        ax = fig.add_subplot(1, 2, 1, projection="3d")
        ax.scatter(*X.reshape(-1, 6)[:, :3].T, marker="*")
        ax.set_title("(e) jittered samples, X123")
        ax = fig.add_subplot(1, 2, 2, projection="3d")
        sub = query[:300]
        out = direct.complete(sub).x[:, 3:]
        for a, b in zip(out, target[:300]):
            ax.plot(*np.stack([a, b]).T, color="r", lw=0.6)
        ax.set_title("(h) completion - target, X456 (direct)")
        ctx.savefig(fig, "fig-5.5", res)
    return res


def _puma_errors(model: PSOM, arm: PumaProblem, q: NDArray[np.float64],
                 metric: ArrayLike | None = None) -> tuple[float, float]:
    """Mean position error (mm) and joint-angle error (deg) of completing the angles of the
    poses of ``q`` (B, 3) on ``arm``, with ``metric`` (None: the model's default)."""
    goal = arm.queries(q)
    pred = arm.angles(model.complete(goal, metric, margin=0.1).x)
    return (arm.position_error(pred, goal).mean(),
            np.degrees(np.linalg.norm(pred - q, axis=1)).mean())


def _decay(steps: int) -> np.ndarray:
    """The book's learning rate: 0.7 decreasing exponentially to 0.3 over ``steps`` steps."""
    return 0.7 * (0.3 / 0.7) ** (np.arange(steps) / (steps - 1))


def _adaptation(ctx: Context, arms: tuple[PumaProblem, PumaProblem], clean: PSOM,
                eps: NDArray[np.float64], marks: NDArray[np.int_], half: int, n_test: int,
                seeds: int) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Fig. 8.8's learning curves for one learning-rate schedule: mean position and angle
    errors (seeds, marks) and the errors on the first arm right before the change (seeds, 2)."""
    cart = np.zeros((seeds, marks.size))
    ang = np.zeros((seeds, marks.size))
    jump = np.zeros((seeds, 2))
    for k in range(seeds):
        rng = np.random.default_rng(ctx.seed + k)
        W = clean.weights.copy()
        W[..., 3:] += rng.normal(0.0, 50.0, W[..., 3:].shape)
        model = PSOM(W, clean.nodes, names=clean.names)
        # Training examples are complete (theta, r) pairs: the best match uses all six
        # components; the tests complete theta from r alone.
        full = model.metric_weights.copy()
        inputs = np.r_[np.zeros(3), full[3:]]
        train = [arm.embed(arm.sample_angles(half, rng)) for arm in arms]
        tests = [arm.sample_angles(n_test, rng) for arm in arms]
        for i, t in enumerate(marks):
            phase = 0 if t < half else 1
            if i > 0:
                lo = marks[i - 1]
                chunk = np.concatenate(train)[lo:t]
                model.adapt(chunk, full, rate=eps[lo:t, None], margin=0.1)
            if t == half:
                jump[k] = _puma_errors(model, arms[0], tests[0], inputs)
            cart[k, i], ang[k, i] = _puma_errors(model, arms[phase], tests[phase], inputs)
    return cart, ang, jump


def _steps_to_regain(curve: np.ndarray, marks: np.ndarray, half: int, level: float) -> float:
    """Steps after the change until the mean position error is below ``level``."""
    after = np.flatnonzero((marks >= half) & (curve <= level))
    return float(marks[after[0]] - half) if after.size else float("nan")


#: Fig. 8.8 "regaining the previous positioning accuracy": multiples of the error right
#: before the change that count as regained (the book does not say how close).
REGAIN_FACTORS = (1.1, 1.25, 1.5, 2.0)


@experiment("fig-8.8", section="8.3",
            title="3-DOF Puma C-PSOM: adaptation from noisy data and to a longer tool", plots=True)
def fig_8_8(ctx: Context) -> Result:
    res = Result()
    half = 150 if ctx.quick else 400
    every = 25 if ctx.quick else 10
    seeds = 1 if ctx.quick else 5
    n_test = 100 if ctx.quick else 300
    arms = (puma_problem(3, tool_lz=200.0), puma_problem(3, tool_lz=350.0))
    eps = _decay(2 * half)
    marks = np.arange(0, 2 * half + 1, every)
    clean = arms[0].build(3, "chebyshev")
    cart, ang, jump = _adaptation(ctx, arms, clean, eps, marks, half, n_test, seeds)
    c, a = cart.mean(axis=0), ang.mean(axis=0)

    def at(t: int) -> int:
        return int(np.flatnonzero(marks == t)[0])

    label = lambda t: f"after {t} steps"  # noqa: E731
    res.add("noisy construction (0 steps)", "mean |dr|", None, c[0], "mm")
    res.add("noisy construction (0 steps)", "mean |dtheta|", None, a[0], "deg")
    for steps in sorted({min(50, half), min(100, half), half}):
        res.add(label(steps) + ", l_z = 200 mm", "mean |dr|", None,
                c[at(steps)] if steps < half else jump[:, 0].mean(), "mm")
        res.add(label(steps) + ", l_z = 200 mm", "mean |dtheta|", None,
                a[at(steps)] if steps < half else jump[:, 1].mean(), "deg")
    res.add(f"tool +150 mm, right after the change ({half} steps)", "mean |dr|", None,
            c[at(half)], "mm")
    for steps in (half + 100, 2 * half):
        res.add(label(steps) + ", l_z = 350 mm", "mean |dr|", None, c[at(steps)], "mm")
        res.add(label(steps) + ", l_z = 350 mm", "mean |dtheta|", None, a[at(steps)], "deg")
    q = arms[0].sample_angles(n_test, np.random.default_rng(ctx.seed + 99))
    res.add("noise-free 3x3x3 C-PSOM, l_z = 200 mm (no learning)", "mean |dr|", None,
            _puma_errors(clean, arms[0], q)[0], "mm")
    res.notes.append(
        f"Mean over {seeds} noise draws; {n_test} test configurations per arm, tested by "
        "completing theta from r (metric Eq. 8.3 of the noisy map) and moving the true arm. "
        "Eq. 4.14 with the best match of each complete training example (theta, r) under the "
        f"Eq. 8.3 metric on all six components, eps 0.7 -> 0.3 exponentially over 2 x {half} "
        "steps; training examples exact (the noise is only in the initial data). Finding s* "
        "from r alone instead leaves the noisy Cartesian part uncorrected (|I| = m: only the "
        "angles adapt) and plateaus near 30 mm. The book plots the curves only: rapid "
        "improvement within 50-100 examples, re-adaptation to the previous accuracy within about "
        "100 steps (the book value in the last row is that reading of the text).")
    res.notes.append(
        "Set-up rows ('steps to regain ..., set-ups'): the book does not say how close to the "
        "previous accuracy counts as regained, nor whether eps decays once over both phases or "
        "anew in each; the rows span thresholds of "
        f"{', '.join(f'{f:g}' for f in REGAIN_FACTORS)} x the error right before the change and "
        f"both schedules (the restarted one on {max(1, seeds // 2)} noise draws); NaN where a "
        "threshold is never reached.")
    base = jump[:, 0].mean()
    res.add("steps after the change until |dr| < 1.5 x its pre-change level", "steps", 100.0,
            _steps_to_regain(c, marks, half, 1.5 * base))
    # Set-ups the book leaves open: how close "the previous accuracy" is, and whether the
    # 0.7 -> 0.3 decay runs over all 800 steps or anew in each 400-step phase ("two times
    # 400 steps"). One more run (on fewer noise draws) for the second schedule; the
    # thresholds cost nothing.
    restarted = np.r_[_decay(half), _decay(half)]
    cart2, _, jump2 = _adaptation(ctx, arms, clean, restarted, marks, half, n_test,
                                  max(1, seeds // 2))
    regain = [_steps_to_regain(curve, marks, half, f * level) for curve, level in
              ((c, base), (cart2.mean(axis=0), jump2[:, 0].mean())) for f in REGAIN_FACTORS]
    add_range(res, "steps to regain the previous accuracy, set-ups (threshold, eps schedule)",
              "steps", 100.0, regain)
    plt = plt_or_none(ctx)
    if plt:
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.plot(marks, c, label="<|dr|> [mm]")
        ax2 = ax.twinx()
        ax2.plot(marks, a, color="C1", label="<|dtheta|> [deg]")
        ax.axvline(half, color="0.5", ls=":")
        ax.set_xlabel("learning steps"), ax.set_ylabel("mm"), ax2.set_ylabel("deg")
        fig.legend(loc="upper right")
        ctx.savefig(fig, "fig-8.8", res)
    return res
