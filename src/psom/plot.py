"""Figures of PSOMs and their completions (needs matplotlib: ``pip install "psom[plots]"``).

Every function draws on ``ax`` (a new figure's axes when None: 3-D axes for three
components) and returns the axes, so figures compose with ordinary matplotlib code:

* [`lattice`][psom.plot.lattice]: the manifold's grid lines w(s) along each lattice axis,
  projected on two or three components, with the reference vectors, as the book draws its
  PSOMs (works for [`LocalPSOM`][psom.LocalPSOM] too).
* [`completions`][psom.plot.completions]: a batch's answers, coloured by their
  [`Status`][psom.Status].
* [`residuals`][psom.plot.residuals]: the distribution of a batch's residuals, with
  ``residual_tol`` marked.
* [`history`][psom.plot.history]: the errors recorded by [`psom.adapt`][] or the
  quantization errors recorded by [`psom.self_organize`][].
* [`arm`][psom.plot.arm]: configurations of a Robotics Toolbox robot (say every inverse
  kinematics solution of [`psom.robotics.ik`][] with ``solutions="all"``), drawn as the
  chains of their joint positions, with the goal.

Examples
--------
>>> import matplotlib
>>> matplotlib.use("Agg")
>>> from psom import PSOM
>>> from psom.plot import lattice
>>> model = PSOM.from_function(lambda s: s[:, :1] * s[:, 1:], [(0, 1), (0, 1)], (3, 3))
>>> ax = lattice(model, [0, 2])
>>> len(ax.lines)          # 3 grid curves per axis, and the reference vectors
7
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from .errors import PSOMError, ShapeError

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from ._learning import Adaptation, SelfOrganized
    from ._manifold import PSOM
    from ._search import Completion

#: A component given by name or by index.
Component = str | int

__all__ = ["lattice", "completions", "residuals", "history", "arm", "STATUS_COLORS"]

#: Colour of each completion status (by ``Status`` value): matched, extrapolated, nearest
#: point of the manifold, not converged.
STATUS_COLORS = ("tab:green", "tab:orange", "tab:red", "0.35")


def _pyplot() -> Any:
    try:
        import matplotlib.pyplot as plt
    except ImportError as exc:
        raise ImportError("psom.plot needs matplotlib: pip install 'psom[plots]'") from exc
    return plt


def _axes(ax: Axes | None, dims: int) -> Axes:
    """``ax``, or new axes (3-D for three components); refuses 2-D axes for a 3-D plot."""
    if ax is None:
        fig = _pyplot().figure()
        return fig.add_subplot(111, projection="3d" if dims == 3 else None)
    if dims == 3 and getattr(ax, "name", "") != "3d":
        raise PSOMError("three components need 3-D axes (projection='3d'); "
                        f"got {type(ax).__name__} named {getattr(ax, 'name', '?')!r}")
    return ax


def _columns(components: Component | Sequence[Component], names: Sequence[str] | None,
             d: int) -> list[int]:
    """Component indices from names or indices: 2 or 3 distinct components of d."""
    if isinstance(components, (str, int, np.integer)):
        components = [components]
    cols = []
    for c in components:
        if isinstance(c, str):
            if names is None or c not in names:
                raise PSOMError(f"components: no component named {c!r}; "
                                f"expected one of {list(names or [])} or an index")
            cols.append(list(names).index(c))
        elif isinstance(c, (int, np.integer)) and -d <= c < d:
            cols.append(int(c) % d)
        else:
            raise PSOMError(f"components: got {c!r}; expected a name or an index in [0, {d})")
    if len(cols) not in (2, 3) or len(set(cols)) != len(cols):
        raise ShapeError(f"components: need 2 or 3 distinct components, got {list(components)}")
    return cols


def _label(ax: Axes, cols: list[int], names: Sequence[str] | None) -> None:
    labels = [names[c] if names is not None else f"x{c + 1}" for c in cols]
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    if len(cols) == 3:
        axes3d: Any = ax  # 3-D axes (Axes3D), typed as the Axes they extend
        axes3d.set_zlabel(labels[2])


def lattice(model: PSOM, components: Sequence[Component], ax: Axes | None = None, *,
            lines: int | Sequence[int] | None = None, along: Sequence[int] | None = None,
            samples: int = 20, extend: float = 0.0, nodes: str | None = "points",
            node_style: dict[str, Any] | None = None, **style: Any) -> Axes:
    """Draw the manifold's grid: w(s) evaluated densely along lines parallel to each axis of S.

    Parameters
    ----------
    model : PSOM or LocalPSOM
    components : sequence of 2 or 3 names or indices
        The embedding components to project on (x, y[, z]).
    ax : matplotlib Axes, optional
        Where to draw; 3-D axes for three components. Default: a new figure.
    lines : int or sequence of m int, optional
        Levels per axis of S at which grid curves run (evenly spaced; one number for
        every axis or one per axis); 0 draws no curves (the reference vectors only).
        Default: the node positions, so the curves pass through the reference vectors
        (as in the book's figures).
    along : sequence of int, optional
        The axes of S whose grid curves are drawn (default: all), e.g. ``(0, 1)`` for a
        3-D lattice drawn as stacked 2-D sheets.
    samples : int
        Points per curve and node interval (the curves are drawn as polylines).
    extend : float
        Widen the drawn parameter range by this fraction of the node span at each end,
        to show how the manifold extrapolates (0: the node box).
    nodes : {"points", "lattice", None}
        Mark the reference vectors w_a, join them by straight lattice lines as well
        ("lattice"), or draw the manifold only (None).
    node_style : dict, optional
        Passed to ``ax.plot`` for the reference vectors (default: small black dots).
    **style
        Passed to ``ax.plot`` for the grid curves (default: thin, colour "C0"; on 3-D
        axes thinner, and lighter where the reference vectors are drawn, on top of every
        curve); a ``label`` goes on the first curve only, so a legend lists the grid
        once.

    Returns
    -------
    Axes
        ``ax.lines`` holds the grid curves first (axis 1's, then axis 2's, ...), then the
        reference vectors.
    """
    cols = _columns(components, model.names, model.d)
    if nodes not in ("points", "lattice", None):
        raise PSOMError(f"nodes must be 'points', 'lattice' or None, got {nodes!r}")
    if int(samples) != samples or samples < 1:
        raise PSOMError(f"samples must be a positive integer, got {samples!r}")
    counts = None if lines is None else np.broadcast_to(np.asarray(lines), (model.m,))
    if counts is not None and (counts.dtype.kind not in "iu" or np.any(counts < 0)
                               or np.any(counts == 1) or (np.any(counts == 0)
                                                          and np.any(counts != 0))):
        raise PSOMError(f"lines must be 0 or integers >= 2, one or {model.m} of them "
                        f"(or None: one per node), got {lines!r}")
    families = list(range(model.m)) if along is None else [int(v) for v in along]
    if any(not 0 <= v < model.m for v in families):
        raise PSOMError(f"along must list axes of S in [0, {model.m}), got {families}")
    if not (np.isfinite(extend) and extend >= 0):
        raise PSOMError(f"extend must be a finite fraction >= 0, got {extend!r}")
    ax = _axes(ax, len(cols))
    three_d = len(cols) == 3
    if three_d:
        # mplot3d sorts artists by depth, which buries nodes under curves in front of
        # them: draw in zorder instead, so the nodes always lie on top
        axes3d: Any = ax  # Axes3D, typed as the Axes it extends
        axes3d.computed_zorder = False
    # in 3-D many curves overlap in projection: thinner, and lighter under the nodes, so
    # the nodes and the shape stay readable
    thin = {"lw": 0.8} if not three_d else {"lw": 0.5} if nodes is None else \
        {"lw": 0.5, "alpha": 0.6}
    style = {"color": "C0", "zorder": 1, **thin, **style}
    label = style.pop("label", None)
    lower = np.array([a[0] for a in model.nodes])
    upper = np.array([a[-1] for a in model.nodes])
    lower, upper = lower - extend * (upper - lower), upper + extend * (upper - lower)
    if counts is None:
        levels = [np.asarray(a, dtype=float) for a in model.nodes]
        if extend:
            levels = [np.concatenate([[lo], a, [hi]]) for a, lo, hi in zip(levels, lower, upper)]
    else:
        levels = [np.linspace(lo, hi, int(n)) for lo, hi, n in zip(lower, upper, counts)]
    for v in families if counts is None or np.all(counts > 0) else []:
        path = np.linspace(lower[v], upper[v], samples * (model.shape[v] - 1) + 1)
        others = [levels[u] if u != v else path for u in range(model.m)]
        grid = np.stack(np.meshgrid(*others, indexing="ij"), axis=-1)
        curves = np.moveaxis(model(grid, cols), v, -2).reshape(-1, path.size, len(cols))
        for curve in curves:
            ax.plot(*curve.T, label=label, **style)
            label = None
    if nodes is not None:
        W = model.weights[..., cols]
        marks = {"ls": "none", "marker": "o", "color": "k", "ms": 3, "zorder": 3,
                 **(node_style or {})}
        ax.plot(*W.reshape(-1, len(cols)).T, **marks)
        if nodes == "lattice":
            for v in range(model.m):
                for row in np.moveaxis(W, v, -2).reshape(-1, model.shape[v], len(cols)):
                    ax.plot(*row.T, color=marks["color"], lw=0.8 if three_d else 1.2,
                            zorder=2)
    _label(ax, cols, model.names)
    return ax


def _status(result: Completion) -> np.ndarray:
    return np.atleast_1d(np.asarray(result.status, dtype=int))


def completions(result: Completion, components: Sequence[Component],
                truth: ArrayLike | None = None, ax: Axes | None = None, *,
                names: Sequence[str] | None = None, **style: Any) -> Axes:
    """Scatter a batch's completions x, one colour per status, with a legend of the counts.

    Parameters
    ----------
    result : Completion
        A batch (or single) completion.
    components : sequence of 2 or 3 names or indices
        Components of x to project on; names are those the result carries
        (``result.names``, the names of the model that answered).
    truth : array_like, shape (B, d) or (d,), optional
        The true vectors: each answer is joined to its truth by a thin grey segment (a
        row holding NaN in the drawn components gets none), the truth marked by an open
        circle, so each error is seen.
    ax : matplotlib Axes, optional
        Where to draw; 3-D axes for three components. Default: a new figure.
    names : sequence of str, optional
        Component names, for a result that carries none (``result.names`` is None).
    **style
        Passed to ``ax.scatter`` (default marker size 6).

    Returns
    -------
    Axes
        One scatter collection per status present, labelled "matched (n)" and so on,
        then the truth segments (one collection) and the truth points; the legend lies
        outside the axes, to the right, clear of the data (save with
        ``bbox_inches="tight"`` to keep it).

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> from psom import PSOM
    >>> model = PSOM.from_function(np.sin, [(0.0, 1.5)], [5], names=["q", "y"])
    >>> q = np.array([0.3, 0.6, 0.9])
    >>> result = model.complete(np.c_[np.full(3, np.nan), np.sin(q)])
    >>> ax = completions(result, ["q", "y"], truth=np.c_[q, np.sin(q)])
    >>> [t.get_text() for t in ax.get_legend().get_texts()]
    ['matched (3)', 'answer - truth', 'truth']
    """
    from ._search import Status

    x = np.atleast_2d(result.x)
    given = getattr(result, "names", None)
    if names is None:
        names = given
    cols = _columns(components, names, x.shape[1])
    target = None
    if truth is not None and hasattr(truth, "scatter"):
        raise PSOMError("truth: got matplotlib Axes; pass the axes as ax= (the third "
                        "argument is the true vectors)")
    if truth is not None:
        target = np.atleast_2d(np.asarray(truth, dtype=float))
        if target.shape != x.shape:
            raise ShapeError(f"truth must have the shape of result.x, {np.shape(result.x)}, "
                             f"got {np.shape(truth)}")
    ax = _axes(ax, len(cols))
    status = _status(result)
    style = {"s": 6, "zorder": 3, **style}
    for st in Status:
        hit = status == st
        if np.any(hit):
            label = f"{st.name.lower().replace('_', ' ')} ({int(hit.sum())})"
            ax.scatter(*x[hit][:, cols].T, color=STATUS_COLORS[st], label=label, **style)
    if target is not None:
        segments = np.stack([x[:, cols], target[:, cols]], axis=1)
        segments = segments[np.isfinite(segments).all(axis=(1, 2))]
        if len(cols) == 3:
            from mpl_toolkits.mplot3d.art3d import Line3DCollection

            lines: Any = Line3DCollection(list(segments), colors="0.45", linewidths=0.6,
                                          label="answer - truth", zorder=2)
            ax.add_collection(lines)
        else:
            from matplotlib.collections import LineCollection

            lines = LineCollection(list(segments), colors="0.45", linewidths=0.6,
                                   label="answer - truth", zorder=2)
            ax.add_collection(lines)
        known = np.isfinite(target[:, cols]).all(axis=1)
        drawing: Any = ax  # 2-D or 3-D scatter: the points' coordinates as positionals
        drawing.scatter(*target[known][:, cols].T, s=style["s"] * 2, facecolors="none",
                        edgecolors="0.3", linewidths=0.6, label="truth", zorder=2)
        ax.autoscale_view()
    _legend_outside(ax, title="status")
    _label(ax, cols, names)
    return ax


def _legend_outside(ax: Axes, **options: Any) -> None:
    """The legend to the right of the axes, where it hides no data."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.15 if ax.name == "3d" else 1.02, 1.0),
              borderaxespad=0.0, **options)


def residuals(result: Completion, ax: Axes | None = None, *, residual_tol: float | None = None,
              bins: int = 40, **style: Any) -> Axes:
    """Histogram of a batch's residuals on a log scale, with ``residual_tol`` marked.

    Parameters
    ----------
    result : Completion
    ax : matplotlib Axes, optional
    residual_tol : float, optional
        The tolerance the batch was completed with (default: the
        [`SearchOptions`][psom.SearchOptions] default); drawn as a dashed vertical line.
    bins : int
        Number of logarithmically spaced bins.
    **style
        Passed to ``ax.hist``.

    Returns
    -------
    Axes
        Residuals of exactly zero are counted in the lowest bin.
    """
    from ._search import SearchOptions

    if residual_tol is None:
        residual_tol = SearchOptions().residual_tol
    r = np.atleast_1d(np.asarray(result.residual, dtype=float))
    r = r[np.isfinite(r)]
    if r.size == 0:
        raise PSOMError("residuals: the result holds no finite residual to plot")
    positive = r[r > 0]
    floor = min(positive.min() if positive.size else residual_tol, residual_tol) / 10.0
    top = max(r.max(), residual_tol) * 10.0
    r = np.maximum(r, floor)
    ax = _axes(ax, 2)
    ax.hist(r, bins=np.geomspace(floor, top, int(bins) + 1).tolist(), **{"color": "C0", **style})
    ax.set_xscale("log")
    ax.axvline(residual_tol, color="k", ls="--", label=f"residual_tol = {residual_tol:g}")
    ax.set_xlabel("residual")
    ax.set_ylabel("queries")
    _legend_outside(ax)
    return ax


def history(record: Adaptation | SelfOrganized | ArrayLike, ax: Axes | None = None,
            **style: Any) -> Axes:
    """Plot a learning history: [`Adaptation`][psom.Adaptation] or
    [`SelfOrganized`][psom.SelfOrganized].

    Parameters
    ----------
    record : Adaptation, SelfOrganized or array_like
        An ``Adaptation`` draws the error before each step and right after it; a
        ``SelfOrganized`` its quantization error after every update; an array its values.
    ax : matplotlib Axes, optional
    **style
        Passed to ``ax.plot`` of the main curve.

    Returns
    -------
    Axes
        Log-scaled y axis.
    """
    from ._learning import Adaptation, SelfOrganized

    ax = _axes(ax, 2)
    if isinstance(record, Adaptation):
        steps = np.arange(1, record.error.size + 1)
        ax.plot(steps, record.error, **{"color": "C0", "lw": 0.8, "label": "before step",
                                        **style})
        ax.plot(steps, record.error_after, color="C1", lw=0.8, label="after step")
        ax.set_xlabel("training vector")
        ax.set_ylabel("|x - w(s*)|")
        _legend_outside(ax)
    elif isinstance(record, SelfOrganized):
        qe = np.asarray(record.history)
        ax.plot(np.arange(1, qe.size + 1), qe, **{"color": "C0", **style})
        ax.set_xlabel("update")
        ax.set_ylabel("quantization error")
    else:
        values = np.asarray(record, dtype=float)
        if values.ndim != 1 or values.size == 0:
            raise ShapeError(f"history: expected an Adaptation, a SelfOrganized or a 1-D "
                             f"array, got shape {values.shape}")
        ax.plot(np.arange(1, values.size + 1), values, **style)
    ax.set_yscale("log")
    return ax


def arm(robot: Any, q: Any, ax: Axes | None = None, *, target: Any = None,
        labels: Sequence[str] | None = None, **style: Any) -> Axes:
    """Draw arm configurations in 3-D: each one the chain of its frames' origins (base,
    joints, tool), its joints as markers.

    Parameters
    ----------
    robot : Robotics Toolbox robot
        Anything with ``n`` joints and ``fkine_all(q)`` (DHRobot, ERobot / URDF Robot).
    q : array_like (robot.n,) or (S, robot.n), a list of such, or an IKResult
        The configurations: one, a stack, the list that ``ik(..., solutions="all")``
        returns for one goal, or the result of `psom.robotics.ik` (its ``q``).
    ax : 3-D matplotlib Axes, optional
    target : array_like (3,) or (4, 4) or SE3, optional
        The goal: its position is marked (a black star).
    labels : sequence of str, optional
        One legend entry per configuration (default ``"q1"``, ``"q2"``, ...); the legend
        lies outside the axes.
    **style
        Passed to ``ax.plot`` of every chain (``lw``, ``alpha``, ...).

    Returns
    -------
    Axes
        The chains are ``ax.lines`` in the order of ``q``.
    """
    from .errors import NonFiniteError

    n = getattr(robot, "n", None)
    if not isinstance(n, int) or not callable(getattr(robot, "fkine_all", None)):
        raise PSOMError(f"robot must be a Robotics Toolbox robot (n joints and fkine_all), got "
                        f"{type(robot).__name__}")
    if hasattr(q, "q") and hasattr(q, "status"):  # an IKResult
        q = q.q
    if isinstance(q, (list, tuple)) and q and all(np.ndim(a) >= 1 for a in q):
        q = np.concatenate([np.atleast_2d(np.asarray(a, dtype=float)) for a in q], axis=0)
    Q = np.atleast_2d(np.asarray(q, dtype=float))
    if Q.ndim != 2 or Q.shape[1] != n or Q.shape[0] == 0:
        raise ShapeError(f"arm: q must have shape ({n},) or (S, {n}) for robot "
                         f"{getattr(robot, 'name', '?')!r}, got {np.shape(q)}")
    if not np.isfinite(Q).all():
        raise NonFiniteError("arm: q holds NaN or infinity")
    if labels is not None and len(labels) != Q.shape[0]:
        raise ShapeError(f"arm: {Q.shape[0]} configurations need as many labels, got "
                         f"{len(labels)}")
    ax = _axes(ax, 3)
    for i, qi in enumerate(Q):
        points = np.array([frame.t for frame in robot.fkine_all(qi)])
        label = labels[i] if labels is not None else f"q{i + 1}"
        ax.plot(*points.T, **{"marker": "o", "ms": 3, "lw": 1.5, "label": label, **style})
    if target is not None:
        T = np.asarray(getattr(target, "A", target), dtype=float)
        goal = T[:3, 3] if T.shape == (4, 4) else T
        if goal.shape != (3,) or not np.isfinite(goal).all():
            raise ShapeError(f"arm: target must be a finite position (3,) or frame (4, 4), "
                             f"got shape {T.shape}")
        ax.scatter(goal[0], goal[1], goal[2], color="k", marker="*", s=80,  # type: ignore[misc]
                   label="goal", zorder=5)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("z")  # type: ignore[attr-defined]  # (3-D axes)
    _legend_outside(ax)
    return ax
