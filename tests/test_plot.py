"""psom.plot draws what it claims: artists are counted and compared, never pixels."""

import sys

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import psom  # noqa: E402
from psom import PSOM, LocalPSOM, PSOMError, ShapeError  # noqa: E402
from psom import plot  # noqa: E402


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def saddle(shape=(3, 4)):
    return PSOM.from_function(lambda s: s[:, :1] * s[:, 1:], [(0.0, 1.0), (0.0, 2.0)], shape,
                              names=["a", "b", "c"])


def test_lattice_draws_one_curve_per_lattice_line_through_the_reference_vectors():
    model = saddle()
    ax = plot.lattice(model, ["a", "c"], samples=10)
    # axis 1 lines: one per node of axis 2 (4), axis 2 lines: one per node of axis 1 (3)
    assert len(ax.lines) == 4 + 3 + 1
    first = ax.lines[0].get_xydata()
    assert first.shape == (10 * 2 + 1, 2)
    # every `samples`-th point of a curve is a node: the curve passes through w_a
    np.testing.assert_allclose(first[::10], model.weights[:, 0][:, [0, 2]], atol=1e-12)
    nodes = ax.lines[-1].get_xydata()
    np.testing.assert_allclose(nodes, model.weights.reshape(-1, 3)[:, [0, 2]])
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("a", "c")


def test_lattice_curves_follow_the_manifold_between_nodes():
    model = saddle()
    curve = plot.lattice(model, [1, 2], samples=7).lines[5].get_xydata()   # an axis-2 line
    s = np.stack([np.full(curve.shape[0], 0.5), curve[:, 0]], axis=1)
    np.testing.assert_allclose(curve[:, 1], model(s)[:, 2], atol=1e-12)


def test_lattice_in_3d_with_lines_extension_and_node_polygons():
    model = saddle()
    ax = plot.lattice(model, [0, 1, 2], lines=5, extend=0.25, nodes="lattice")
    assert ax.name == "3d"
    assert len(ax.lines) == 5 + 5 + 1 + (4 + 3)
    xs = np.concatenate([ln.get_data_3d()[0] for ln in ax.lines[:10]])
    assert xs.min() == pytest.approx(-0.25) and xs.max() == pytest.approx(1.25)


def test_lattice_levels_per_axis_and_a_chosen_family_of_curves():
    model = PSOM.from_function(lambda s: s[:, :1] * s[:, 1:2] + s[:, 2:], [(0.0, 1.0)] * 3,
                               (2, 2, 2))
    ax = plot.lattice(model, [0, 1, 3], lines=(6, 6, 3), along=(0, 1), nodes=None)
    assert len(ax.lines) == 6 * 3 + 6 * 3            # sheets at 3 levels of axis 3
    z = np.unique(np.round(np.concatenate([ln.get_data_3d()[2] for ln in ax.lines]), 9))
    assert z.size > 3                                # x4 = s1 s2 + s3 varies along the sheets
    with pytest.raises(PSOMError, match="along"):
        plot.lattice(model, [0, 1], along=(3,))
    with pytest.raises(PSOMError, match="lines must be"):
        plot.lattice(model, [0, 1], lines=(2, 1, 2))


def test_lattice_of_a_local_psom_and_given_axes():
    model = LocalPSOM.from_function(lambda s: np.sin(3 * s[:, :1]) * s[:, 1:],
                                    [(0.0, 1.0), (0.0, 1.0)], (6, 5), subgrid=3)
    fig, ax = plt.subplots()
    assert plot.lattice(model, [0, 2], ax=ax, color="r") is ax
    assert len(ax.lines) == 5 + 6 + 1
    assert matplotlib.colors.same_color(ax.lines[0].get_color(), "r")
    curve = ax.lines[0].get_xydata()
    s = np.stack([curve[:, 0], np.zeros(curve.shape[0])], axis=1)
    np.testing.assert_allclose(curve[:, 1], model(s)[:, 2], atol=1e-12)


def test_lattice_refuses_bad_components_and_2d_axes_for_3_components():
    model = saddle()
    with pytest.raises(PSOMError, match="no component named 'z'"):
        plot.lattice(model, ["a", "z"])
    with pytest.raises(ShapeError, match="2 or 3 distinct"):
        plot.lattice(model, [0, 0])
    with pytest.raises(PSOMError, match="index in"):
        plot.lattice(model, [0, 7])
    fig, ax = plt.subplots()
    with pytest.raises(PSOMError, match="3-D axes"):
        plot.lattice(model, [0, 1, 2], ax=ax)
    with pytest.raises(PSOMError, match="nodes must be"):
        plot.lattice(model, [0, 1], nodes="stars")


def test_history_of_adaptation_self_organization_and_an_array():
    model = PSOM([[-1.0, 0.0], [0.0, 0.0], [1.0, 0.0]])
    x1 = np.random.default_rng(0).uniform(-1, 1, 50)
    record = psom.adapt(model, np.stack([x1, x1 ** 2], axis=1), [1.0, 0.0], rate=0.5)
    ax = plot.history(record)
    assert len(ax.lines) == 2 and ax.get_yscale() == "log"
    np.testing.assert_allclose(ax.lines[0].get_ydata(), record.error)
    np.testing.assert_allclose(ax.lines[1].get_ydata(), record.error_after)

    X = np.random.default_rng(1).uniform(size=(100, 2))
    som = psom.self_organize(X, (4, 4), steps=30, random_state=0)
    assert som.history.shape == (31,) and som.history[-1] == som.quantization_error
    assert som.history[-1] < som.history[0]
    ax = plot.history(som)
    np.testing.assert_allclose(ax.lines[0].get_ydata(), som.history)
    online = psom.self_organize(X, (4, 4), method="online", steps=250, random_state=0)
    assert online.history.shape == (3 + 1,)        # passes starting at 0, 100, 200; final
    assert len(plot.history([3.0, 2.0, 1.0]).lines) == 1
    with pytest.raises(ShapeError, match="1-D"):
        plot.history(np.ones((2, 2)))


def test_missing_matplotlib_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib.pyplot", None)
    with pytest.raises(ImportError, match=r"psom\[plots\]"):
        plot.lattice(saddle(), [0, 2])


def test_completions_are_coloured_by_status_with_counts_in_the_legend():
    model = saddle()
    X = np.full((6, 3), np.nan)
    X[:, :2] = [[0.2, 0.5], [0.8, 1.5], [0.5, 1.0], [1.5, 1.0], [0.1, 0.1], [0.9, 1.9]]
    X[3, 2] = 5.0                        # off the manifold
    result = model.complete(X)
    ax = plot.completions(result, ["a", "c"], names=model.names)
    status = np.asarray(result.status)
    assert len(set(status.tolist())) >= 2
    present = [st for st in psom.Status if np.any(status == st)]
    assert len(ax.collections) == len(present)
    for coll, st in zip(ax.collections, present):
        assert matplotlib.colors.same_color(coll.get_facecolor()[0], plot.STATUS_COLORS[st])
        np.testing.assert_allclose(coll.get_offsets(), result.x[status == st][:, [0, 2]])
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels[0] == f"matched ({int(np.sum(status == 0))})"


def test_residuals_histogram_counts_every_query_and_marks_the_tolerance():
    model = saddle()
    X = np.random.default_rng(2).uniform(0, 1, (40, 3))
    X[:, 1] *= 2
    result = model.complete(X, [1.0, 1.0, 1.0])
    ax = plot.residuals(result, residual_tol=0.01)
    assert ax.get_xscale() == "log"
    assert sum(p.get_height() for p in ax.patches) == 40
    assert ax.lines[-1].get_xdata()[0] == 0.01


def test_completions_in_3d_and_of_a_single_query():
    model = saddle()
    one = model.complete([0.4, 1.0, np.nan])
    ax = plot.completions(one, [0, 1, 2])
    assert ax.name == "3d" and len(ax.collections) == 1
    assert ax.get_legend().get_texts()[0].get_text() == "matched (1)"


def test_residuals_of_exact_matches_land_in_the_lowest_bin():
    model = saddle()
    X = np.full((5, 3), np.nan)
    X[:, :2] = model.node_points().reshape(-1, 2)[:5]          # exactly on nodes: residual 0
    result = model.complete(X)
    ax = plot.residuals(result)
    heights = [p.get_height() for p in ax.patches]
    assert sum(heights) == 5 and heights[0] == int(np.sum(result.residual <= 1e-12))


def _off_and_on_targets():
    model = saddle()
    rng = np.random.default_rng(3)
    S = rng.uniform(0.05, 0.95, (12, 2)) * [1.0, 2.0]
    truth = np.c_[S, S[:, 0] * S[:, 1]]
    X = truth.copy()
    X[:, 0] = np.nan
    X[::4, 2] += 3.0                         # off the manifold: answers far from the truth
    return model, model.complete(X), truth


def test_completions_read_the_names_the_result_carries_and_draw_answer_to_truth():
    model, result, truth = _off_and_on_targets()
    assert result.names == model.names
    ax = plot.completions(result, ["a", "c"], truth=truth)      # no names= needed
    status = np.asarray(result.status)
    present = [st for st in psom.Status if np.any(status == st)]
    segments, points = ax.collections[len(present)], ax.collections[len(present) + 1]
    drawn = np.array(segments.get_segments())
    np.testing.assert_allclose(drawn[:, 0], result.x[:, [0, 2]])     # from each answer
    np.testing.assert_allclose(drawn[:, 1], truth[:, [0, 2]])        # to its truth
    np.testing.assert_allclose(points.get_offsets(), truth[:, [0, 2]])
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels[-2:] == ["answer - truth", "truth"]


def test_truth_rows_with_nan_get_no_segment_and_wrong_shapes_are_refused():
    model, result, truth = _off_and_on_targets()
    truth[2, 0] = np.nan
    k = len({int(v) for v in np.asarray(result.status)})
    ax = plot.completions(result, ["a", "c"], truth=truth)
    assert len(ax.collections[k].get_segments()) == len(truth) - 1
    ax = plot.completions(result, ["a", "b", "c"], truth=truth)
    assert ax.name == "3d"
    assert type(ax.collections[k]).__name__ == "Line3DCollection"
    with pytest.raises(ShapeError, match="truth must have the shape"):
        plot.completions(result, ["a", "c"], truth=truth[:, :2])
    fig, ax2 = plt.subplots()
    with pytest.raises(PSOMError, match="ax="):
        plot.completions(result, ["a", "c"], ax2)


@pytest.mark.parametrize("draw", [
    lambda r: plot.completions(r, ["a", "c"]),
    lambda r: plot.completions(r, ["a", "b", "c"]),
    lambda r: plot.residuals(r),
])
def test_legends_lie_outside_the_data(draw):
    _, result, truth = _off_and_on_targets()
    ax = draw(result)
    fig = ax.figure
    fig.canvas.draw()
    legend = ax.get_legend().get_window_extent()
    axes = ax.get_window_extent()
    assert legend.x0 >= axes.x1 - 1e-6          # right of the axes: it covers no data


def test_3d_lattice_draws_thin_curves_under_the_nodes():
    model = PSOM.from_function(lambda s: (s[:, :1] * s[:, 1:2] + s[:, 2:] ** 2),
                               [(0, 1)] * 3, (3, 3, 3), names=["a", "b", "c", "y"])
    ax = plot.lattice(model, ["a", "b", "y"])
    curves, nodes = ax.lines[:-1], ax.lines[-1]
    assert ax.computed_zorder is False          # zorder decides, not mplot3d's depth sort
    assert all(c.get_zorder() < nodes.get_zorder() for c in curves)
    assert all(c.get_linewidth() <= 0.5 and c.get_alpha() < 1 for c in curves)
    bare = plot.lattice(model, ["a", "b", "y"], nodes=None)     # no nodes: no need to fade
    assert all(c.get_linewidth() <= 0.5 and c.get_alpha() is None for c in bare.lines)
    flat = plot.lattice(saddle(), ["a", "c"])
    assert flat.lines[0].get_linewidth() == 0.8  # 2-D keeps the book's line weight


def test_arm_draws_every_ik_solution_of_a_goal_through_the_robots_own_frames():
    rtb = pytest.importorskip("roboticstoolbox")
    from psom import robotics

    puma = rtb.models.DH.Puma560()
    ws = robotics.workspace(puma)
    q_true = np.array([0.3, -0.5, 0.4, 0.2, 0.6, -0.1])
    T = puma.fkine(q_true)
    every = robotics.ik(ws, puma, T, solutions="all", q0=q_true)
    assert len(every) >= 2  # a Puma pose has several configurations inside its limits
    ax = plot.arm(puma, every, target=T)
    assert len(ax.lines) == len(every)
    for line, q in zip(ax.lines, every):
        x, y, z = line.get_data_3d()
        tip = np.array([x[-1], y[-1], z[-1]])
        # each chain ends at the tool frame of its configuration, which reaches the goal
        np.testing.assert_allclose(tip, puma.fkine(q).t, atol=1e-12)
        np.testing.assert_allclose(tip, T.t, atol=1e-6)
    assert [t.get_text() for t in ax.get_legend().get_texts()][-1] == "goal"
    result = robotics.ik(ws, puma, T)
    assert len(plot.arm(puma, result).lines) == 1  # an IKResult draws its q
    plt.close("all")


def test_arm_refuses_wrong_shapes_non_finite_angles_and_non_robots():
    rtb = pytest.importorskip("roboticstoolbox")
    puma = rtb.models.DH.Puma560()
    with pytest.raises(ShapeError, match=r"\(6,\) or \(S, 6\)"):
        plot.arm(puma, np.zeros(5))
    with pytest.raises(psom.NonFiniteError):
        plot.arm(puma, [0.0, np.nan, 0, 0, 0, 0])
    with pytest.raises(ShapeError, match="labels"):
        plot.arm(puma, np.zeros((2, 6)), labels=["only one"])
    with pytest.raises(ShapeError, match="target"):
        plot.arm(puma, np.zeros(6), target=[1.0, 2.0])
    with pytest.raises(PSOMError, match="Robotics Toolbox robot"):
        plot.arm(object(), np.zeros(6))
    plt.close("all")
