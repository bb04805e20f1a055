"""Puma tasks (psom.tasks.puma) and the Table 8.2 / 8.3 reproductions in quick mode."""

import json

import numpy as np
import pytest

from psom import SearchOptions
from psom.baselines import nrms, spread
from psom.errors import PSOMError, ShapeError
from psom.reproduce import Context, registry, rows_json
from psom.tasks import puma


def _rows(result):
    return {(r.label, r.quantity): r.measured for r in result.rows}


@pytest.fixture(scope="module")
def table_8_3():
    return registry()["table-8.3"].run(Context(quick=True))


@pytest.fixture(scope="module")
def table_8_2():
    return registry()["table-8.2"].run(Context(quick=True))


def test_table_8_3_quick_error_ranges(table_8_3):
    rows = _rows(table_8_3)
    mean = {label: rows[(label, "mean position error")] for label, q in rows
            if q == "mean position error" and "samples" not in label}
    assert len(mean) == 6
    assert 3.0 < mean["3x3x3 C-PSOM"] < 40.0
    assert 3.0 < mean["3x3x3 PSOM"] < 40.0
    assert mean["5x5x5 PSOM"] < 1.0 and mean["5x5x5 C-PSOM"] < 1.0
    # More nodes help by an order of magnitude per step, Chebyshev spacing helps at 3^3.
    assert mean["5x5x5 PSOM"] < mean["4x4x4 PSOM"] / 5 < mean["3x3x3 PSOM"] / 25
    assert mean["3x3x3 C-PSOM"] < mean["3x3x3 PSOM"]
    for label, value in mean.items():
        assert rows[(label, "converged")] == 1.0
        assert 0.0 < rows[(label, "NRMS")] < 0.1
        assert rows[(label, "max position error")] >= value
    # In-range targets: s* stays inside the sampled ranges (the domain), although the
    # Chebyshev nodes lie inside them.
    assert rows[("3x3x3 C-PSOM", "extrapolated")] <= 0.01
    book = {(r.label, r.quantity): r.book for r in table_8_3.rows}
    assert book[("3x3x3 PSOM", "mean position error")] == 17
    assert book[("3x3x3 PSOM", "converged")] is None


def test_table_8_3_four_node_rows_follow_the_3_and_5_node_trend(table_8_3):
    # The book's 4^3 rows lie ~1.7x above the log-linear interpolation of its 3^3 and 5^3
    # rows; ours follow the trend of the neighbouring grids (the note lists what was checked).
    quantity = "mean error / sqrt(3^3 mean * 5^3 mean)"
    rows = {(r.label, r.quantity): r for r in table_8_3.rows}
    for label in ("4x4x4 PSOM", "4x4x4 C-PSOM"):
        row = rows[(label, quantity)]
        assert 1.6 < row.book < 1.8
        assert 0.7 < row.measured < 1.4
    assert any(note.startswith("4x4x4 rows:") for note in table_8_3.notes)


def test_table_8_2_quick_error_ranges(table_8_2):
    rows = _rows(table_8_2)
    labels = ["l_z=0 bounded", "l_z=200 bounded", "l_z=0 Chebyshev", "l_z=200 Chebyshev"]
    for label in labels:
        assert 3.0 < rows[(label, "mean position deviation")] < 40.0
        assert 0.005 < rows[(label, "mean approach deviation")] < 0.1
        assert 0.005 < rows[(label, "mean normal deviation")] < 0.1
        assert rows[(label, "converged")] >= 0.9
        assert rows[(label, "gross failures (error > 100 mm)")] <= 0.1
        # A lower cost need not mean a lower Cartesian error, but never a much higher one.
        assert (rows[(label, "mean position error, best of 5 starts")]
                <= 1.05 * rows[(label, "mean position deviation")])
    for lz in (0, 200):
        assert (rows[(f"l_z={lz} Chebyshev", "mean position deviation")]
                < rows[(f"l_z={lz} bounded", "mean position deviation")])
    parsed = json.loads(rows_json(table_8_2))
    assert set(parsed["rows"][0]) == {"label", "quantity", "book", "measured", "unit"}
    assert parsed["rows"][0]["book"] == 19


def test_table_8_3_quick_baseline_rows(table_8_3):
    rows = _rows(table_8_3)
    book = {(r.label, r.quantity): r.book for r in table_8_3.rows}
    for n in (3, 4, 5):
        for kind in ("PSOM", "C-PSOM"):
            label = f"{n}x{n}x{n} {kind}"
            base = f"{label} samples, RBF"
            for quantity in ("mean position error", "NRMS", "max position error"):
                assert np.isfinite(rows[(base, quantity)]) and book[(base, quantity)] is None
            # Trained on the same samples, the thin-plate RBF stays behind the PSOM.
            assert rows[(label, "mean position error")] < 0.6 * rows[(base, "mean position error")]
            forward = "forward q -> r: mean position error"
            assert np.isfinite(rows[(f"{label} samples, RGI", forward)])
    # quick mode leaves out the slow baselines
    assert not any(label.endswith(("GP", "MLP")) for label, _ in rows)
    # RGI's not-a-knot cubic spline through 4 nodes per axis is the PSOM's cubic Lagrange
    # polynomial, so the forward maps agree (to the tolerance of scipy's iterative spline
    # solver); at 3 nodes RGI is linear and far worse.
    for kind in ("PSOM", "C-PSOM"):
        forward = "forward q -> r: mean position error"
        assert rows[(f"4x4x4 {kind} samples, RGI", forward)] == pytest.approx(
            rows[(f"4x4x4 {kind}", forward)], rel=1e-4)
        assert rows[(f"3x3x3 {kind} samples, RGI", forward)] > 2 * rows[(f"3x3x3 {kind}", forward)]


def test_table_8_2_quick_baseline_rows(table_8_2):
    rows = _rows(table_8_2)
    for label in ["l_z=0 bounded", "l_z=200 bounded", "l_z=0 Chebyshev", "l_z=200 Chebyshev"]:
        base = f"{label} samples, RBF"
        for key in ("position", "approach", "normal"):
            assert np.isfinite(rows[(base, f"mean {key} deviation")])
            assert np.isfinite(rows[(base, f"{key} NRMS")])
        assert (rows[(label, "mean position deviation")]
                < 0.8 * rows[(base, "mean position deviation")])


def test_5x5x5_psom_beats_every_baseline_on_its_125_samples():
    from psom.reproduce.puma import MARGIN, _baselines

    problem = puma.puma_problem(3)
    model = problem.build(5, "equidistant")
    X = problem.queries(problem.sample_angles(50, np.random.default_rng(5)))
    psom_err = problem.position_error(problem.angles(model.complete(X, margin=MARGIN).x), X)
    preds = _baselines(Context(), model, problem, X)
    assert set(preds) == {"RBF", "GP", "MLP"}
    for name, q_pred in preds.items():
        err = problem.position_error(q_pred, X)
        assert np.all(np.isfinite(err))
        # ~0.1 mm against a few mm (RBF, GP) to tens of mm (MLP)
        assert psom_err.mean() < 0.1 * err.mean(), name


def test_figure_8_7(tmp_path):
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    result = registry()["table-8.2"].run(Context(quick=True, plots_dir=tmp_path))
    assert [p.name for p in result.figures] == ["fig-8.7.png"]
    assert (tmp_path / "fig-8.7.png").stat().st_size > 10_000


def test_kinematics_round_trip_through_a_4x4x4_psom():
    model, problem = puma.inverse_3dof_problem(4, "equidistant")
    q = problem.sample_angles(40, np.random.default_rng(7))
    r_true = problem.features(q)
    ik = model.mapping(["rx", "ry", "rz"], ["q1", "q2", "q3"], margin=0.1)
    q_pred = ik(r_true)
    # Inverse then true forward: within a few mm of the goal (the book: 2.4 mm on average).
    err = np.linalg.norm(problem.features(q_pred) - r_true, axis=1)
    assert err.mean() < 5.0 and err.max() < 15.0
    np.testing.assert_allclose(q_pred, q, atol=np.radians(3.0))
    # Forward through the PSOM: angles to position.
    fwd = model.mapping(["q1", "q2", "q3"], ["rx", "ry", "rz"])
    assert np.linalg.norm(fwd(q) - r_true, axis=1).mean() < 5.0
    # At the nodes the PSOM is exact in both directions.
    nodes = model.node_points().reshape(-1, 3)
    np.testing.assert_allclose(fwd(nodes), problem.features(nodes), atol=1e-9)


def test_problem_layout_and_units():
    problem = puma.puma_problem(3)
    np.testing.assert_allclose(np.degrees(problem.wrist), [0.0, -45.0, 90.0])
    q = problem.sample_angles(100, np.random.default_rng(0))
    lo, hi = problem.ranges.T
    assert np.all((q >= lo) & (q <= hi))
    # Positions in mm, from the arm with the wrist fixed.
    np.testing.assert_allclose(problem.features(q),
                               1000 * problem.chain.position(problem.full_angles(q)))
    X = problem.queries(q)
    assert X.shape == (100, 6) and np.all(np.isnan(X[:, :3]))
    np.testing.assert_allclose(problem.position_error(q, X), 0.0, atol=1e-9)
    six = puma.puma_problem(6, tool_lz=200.0)
    assert six.d == 15 and six.chain.tool_lz == pytest.approx(0.2)
    dev = six.deviations(six.sample_angles(3, np.random.default_rng(1)), np.zeros((3, 9)))
    assert set(dev) == {"position", "approach", "normal"}
    with pytest.raises(ShapeError):
        problem.deviations(q, np.zeros((100, 4)))
    with pytest.raises(ShapeError):
        problem.features(np.zeros((2, 6)))
    with pytest.raises(PSOMError):
        puma.puma_problem(5)


def test_nrms_definition():
    # The tables' NRMS: RMS |error vector| over RMS |goal - mean goal|.
    rng = np.random.default_rng(3)
    target = rng.normal(size=(200, 3)) * [1.0, 2.0, 3.0] + 10.0
    delta = 0.1 * (target - target.mean(axis=0))
    assert nrms(target + delta, target) == pytest.approx(0.1)
    assert spread(target) == pytest.approx(np.sqrt(np.sum(target.var(axis=0))))


def test_best_of_starts_never_worse_than_the_nearest_start():
    model, problem = puma.inverse_6dof_problem(3, "equidistant")
    X = problem.queries(problem.sample_angles(60, np.random.default_rng(11)))
    single = model.complete(X, margin=0.1)
    best, costs = puma.best_of_starts(model, X, 3, margin=0.1)
    assert costs.shape == (3, 60)
    np.testing.assert_allclose(costs[0], single.cost)
    np.testing.assert_allclose(best.cost, costs.min(axis=0))
    assert best.x.shape == (60, 15) and best.converged.shape == (60,)


def test_in_range_targets_succeed_and_unreachable_ones_never(table_8_3, table_8_2):
    """Issue 11: success >= 99.5 % in range, 0 % for the targets moved 3x out of reach."""
    for result, labels in ((table_8_3, ("3x3x3 PSOM", "3x3x3 C-PSOM", "5x5x5 C-PSOM")),
                           (table_8_2, ("l_z=0 Chebyshev", "l_z=200 Chebyshev"))):
        rows = _rows(result)
        for label in labels:
            assert rows[(label, "success")] >= 0.995, label
            assert rows[(label, "success, targets 3x out of reach")] == 0.0, label
            tol = SearchOptions().residual_tol
            # the residual_tol default separates the two sets
            assert rows[(label, "residual, 99.9th percentile")] < tol
            assert rows[(label, "residual, targets 3x out of reach, minimum")] > tol
    rows = _rows(table_8_2)
    for label in ("l_z=0 bounded", "l_z=200 bounded"):
        assert rows[(label, "success, targets 3x out of reach")] == 0.0
