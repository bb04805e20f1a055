"""The figure reproductions of Sect. 5.3-6.6 and 8.1 on their quick configurations."""

import importlib.util
import math

import numpy as np
import pytest

from psom.reproduce import Context, registry

NAMES = ["fig-5.6", "fig-5.9", "fig-5.10", "fig-6.1", "fig-6.2", "fig-6.3", "fig-6.4", "fig-6.7",
         "fig-6.10", "fig-6.11", "fig-8.5"]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """Each experiment once (quick), with its figure when matplotlib is there: name -> (rows,
    result)."""
    plots = (tmp_path_factory.mktemp("figures") if importlib.util.find_spec("matplotlib")
             else None)
    done = {}

    def get(name):
        if name not in done:
            result = registry()[name].run(Context(quick=True, plots_dir=plots))
            assert result.rows and result.notes
            assert all(r.book is None for r in result.rows)  # pictures only: nothing to compare
            done[name] = {(r.label, r.quantity): r.measured for r in result.rows}, result
        return done[name]

    get.plots = plots
    return get


def test_fig_5_6_two_topologies_split_the_input_space_differently(run):
    rows, _ = run("fig-5.6")
    b = rows[("topology b", "interpolation region area (s* in the node box)")]
    c = rows[("topology c", "interpolation region area (s* in the node box)")]
    both = rows[("both topologies", "area interpolated by both")]
    only_one = rows[("both topologies", "area interpolated by exactly one")]
    assert b > 1.0 and c > 1.0 and both < min(b, c) and only_one > 0.05
    assert math.isclose(b + c, 2 * both + only_one, rel_tol=1e-9)
    # the quadratic output tells the topologies apart, a linear one cannot
    gap = [v for (label, q), v in rows.items() if q == "|quadratic(b) - quadratic(c)|"]
    assert gap[0] > 0.01
    assert rows[("both topologies, where both find an exact s*",
                 "max |linear(b) - linear(c)|")] < 1e-4
    centre = [v for (label, q), v in rows.items() if q == "quadratic output"]
    assert abs(centre[0] - centre[1]) > 0.01


def test_fig_5_9_best_match_jumps_below_the_centre_of_curvature_only(run):
    rows, _ = run("fig-5.9")
    centre = rows[("arch apex", "height of the centre of curvature")]
    heights = sorted({float(label.split("= ")[1].split(",")[0]) for label, _ in rows
                      if label.startswith("sweep")})
    assert min(heights) < centre < max(heights)
    for h in heights:
        gap = rows[(f"sweep x2 = {h:g}", "|s+ - s-| of the equally near best matches at x1 = 0")]
        step = rows[(f"sweep x2 = {h:g}, global best match",
                     "largest step of s* between sweep points")]
        if h < centre:
            assert gap > 0.2 and step > 0.2
            assert abs(rows[(f"sweep x2 = {h:g}, global best match",
                             "x1 where it happens")]) < 0.1
        else:
            assert gap < 1e-6 and step < 0.1


def test_fig_5_10_the_response_turns_discontinuous_just_beyond_the_vertical_tangent(run):
    rows, _ = run("fig-5.10")
    critical = rows[("vertical tangent (min dx1/ds = 0)", "critical shift")]
    # the cubic's slope at the middle is (27 / 8) (4 / 9 - shift): zero at shift 4/9
    assert critical == pytest.approx(4 / 9, abs=1e-5)
    shifts = sorted({float(label.split()[1].rstrip(",")) for label, _ in rows
                     if label.startswith("shift")})
    step = shifts[1] - shifts[0]
    for kind in ("multi-start from the nearest node", "continuation (previous s* first)"):
        first = rows[(kind, "first shift of the sweep with a jump")]
        assert critical < first <= critical + step + 1e-9
        for shift in shifts:
            jump = rows[(f"shift {shift:.2f}, {kind}", "jump of s*")]
            assert (jump == 0.0) == (shift < critical)
            if shift > critical:
                assert jump > 0.3
    for shift in shifts:
        assert rows[(f"shift {shift:.2f}", "exact after 3 restarts")] == 1.0


def test_fig_6_1_multi_start_answers_more_of_the_sweep(run):
    rows, _ = run("fig-6.1")
    quantity = "share of the sweep answered exactly"
    single = rows[("single start (nearest node)", quantity)]
    assert 0.2 < single < 0.9
    assert rows[("multi-start, up to 1 restarts", quantity)] > single
    assert rows[("multi-start, up to 3 restarts", quantity)] == 1.0
    three = rows[("all solutions (psom.solutions)", "share of the sweep with 3 solution(s)")]
    one = rows[("all solutions (psom.solutions)", "share of the sweep with 1 solution(s)")]
    assert three > 0.1 and one > 0.1
    lo = rows[("all solutions", "x1 range with several solutions: from")]
    hi = rows[("all solutions", "x1 range with several solutions: to")]
    assert 0.5 < lo < hi < 2.5


def test_fig_6_2_local_procedure_uses_the_centred_window(run):
    rows, _ = run("fig-6.2")
    label = "query (x1, x3) = (0.37, 0.62)"
    for v in (1, 2):
        a = rows[(label, f"start node a*_{v} (index)")]
        assert rows[(label, f"sub-grid axis {v}: first node index")] == min(max(a - 1, 0), 4)
    assert rows[(label, "s* inside the sub-grid")] == 1.0
    assert rows[(label, "s*_1")] == pytest.approx(0.37, abs=1e-6)
    assert rows[("6x6 grid of (x1, x3)", "max |dx2|")] < 1e-6


def test_fig_6_3_odd_centred_sub_grid_jumps_even_ones_do_not(run):
    rows, _ = run("fig-6.3")
    step = "largest step between grid neighbours"
    goal = rows[("goal (Eq. 6.1)", step)]
    centred = rows[("L-PSOM n'=3 of 5x5", step)]
    assert centred > 2 * max(rows[("L-PSOM n'=2 of 5x5", step)],
                             rows[("L-PSOM n'=4 of 5x5", step)], goal)
    for w in (2, 3, 4):
        assert rows[(f"L-PSOM n'={w} of 5x5", "RMS")] < rows[("PSOM of 5x5", "RMS")]


def test_fig_6_4_continuous_rules_are_mirror_images(run):
    rows, _ = run("fig-6.4")
    step = "largest step between grid neighbours"
    centred = rows[("L-PSOM 3x3 of 5x5, centred (a)", step)]
    for rule in ("lower (b)", "upper (c)"):
        label = f"L-PSOM 3x3 of 5x5, {rule}"
        assert centred > 2 * rows[(label, step)]
        assert rows[(label, "max |x3(x) - x3(-x)| (point symmetry)")] > 0.05
    assert rows[("lower (b) against upper (c)",
                 "max |lower(x) - upper(-x)| (mirror images)")] < 1e-6


def test_fig_6_7_chebyshev_overshoots_less_at_the_margins(run):
    rows, _ = run("fig-6.7")
    margin = "max |error| in the margin (|x|_inf > 0.5)"
    assert rows[("C-PSOM 5x5", margin)] < 0.5 * rows[("PSOM 5x5", margin)]
    assert rows[("C-PSOM 5x5", "RMS")] < rows[("PSOM 5x5", "RMS")]
    assert rows[("L-PSOM 2x2 of 5x5", "RMS")] < rows[("PSOM 5x5", "RMS")]


def test_fig_6_10_cuts_follow_the_target(run):
    rows, _ = run("fig-6.10")
    nrms = [v for (label, q), v in rows.items() if q == "Z-NRMS over the cut"]
    assert len(nrms) == 4 and all(0 < v < 0.5 for v in nrms)


def test_fig_6_11_more_nodes_pick_up_the_resonance_valley(run):
    rows, _ = run("fig-6.11")
    coarse = rows[("3^4 PSOM", "Z-RMS over the cut")]
    assert rows[("(3-of-5)^4 L-PSOM", "Z-RMS over the cut")] < 0.6 * coarse
    assert rows[("5^4 PSOM", "Z-RMS over the cut")] < 0.6 * coarse


def test_fig_8_5_positions_hide_the_lattice_order(run):
    rows, _ = run("fig-8.5")
    share = "sampled share of each joint range (mean over q1..q3)"
    assert rows[("bounded 3x3x3", share)] == pytest.approx(1.0)
    assert rows[("Chebyshev 3x3x3", share)] == pytest.approx(np.cos(np.pi / 6))
    hull = "convex hull volume of the 27 positions"
    work = rows[("workspace (joint ranges, random angles)", "convex hull volume")]
    assert rows[("Chebyshev 3x3x3", hull)] < rows[("bounded 3x3x3", hull)] <= work * 1.001
    for name in ("bounded", "Chebyshev"):
        label = f"{name} 3x3x3"
        assert rows[(label, "samples whose nearest Cartesian neighbour is no lattice "
                            "neighbour")] > 0.2
        assert rows[(label, "turning angle of the lattice lines along q1")] > 20


@pytest.mark.parametrize("name", NAMES)
def test_figures_are_drawn(name, run):
    pytest.importorskip("matplotlib")
    _, result = run(name)
    assert result.figures == [run.plots / f"{name}.png"]
    assert result.figures[0].stat().st_size > 10_000


# ---------------------------------------------------------------- set-ups the book leaves open

def test_add_range_reports_the_span_and_whether_the_book_lies_in_it():
    from psom.reproduce import Result
    from psom.reproduce._common import add_range

    res = Result()
    add_range(res, "x", "q", 2.0, [3.0, float("nan"), 1.0], "mm")
    add_range(res, "y", "q", 5.0, [3.0, 1.0])
    add_range(res, "z", "q", 5.0, [float("nan")])
    measured = [r.measured for r in res.rows]
    assert measured[:4] == [1.0, 3.0, 1.0, 2.0] and measured[4:7] == [1.0, 3.0, 0.0]
    assert np.isnan(measured[7:10]).all() and measured[10:] == [0.0]
    assert all(r.book is None for r in res.rows) and res.rows[0].unit == "mm"


@pytest.mark.parametrize("name, quantity", [("fig-8.3", "mean Cartesian deviation"),
                                            ("table-8.1", "NRMS Cartesian")])
def test_finger_set_up_rows_span_the_variants(name, quantity):
    result = registry()[name].run(Context(quick=True))
    rows = {r.quantity: r.measured for r in result.rows if "finger set-ups" in r.label}
    lo, hi = (rows[f"{quantity}: smallest over the set-ups"],
              rows[f"{quantity}: largest over the set-ups"])
    assert 0 < lo < hi < 5 * lo
    assert f"{quantity}: set-ups with a finite value (of 12)" not in rows  # all finite
    book = next(r.book for r in result.rows if r.label == "PSOM n=3")
    inside = next(v for q, v in rows.items() if "inside the range" in q)
    assert inside == float(lo <= book <= hi)


def test_cube_depth_set_up_rows_span_the_variants():
    result = registry()["table-7.1"].run(Context(quick=True))
    rows = {r.quantity: r.measured for r in result.rows if "depth lattice" in r.label}
    assert rows, "the quick run varies the first far distance-range row"
    for quantity in ("<|dphi|>", "<|dz|>", "<|n.o|>"):
        lo = rows[f"{quantity}: smallest over the set-ups"]
        hi = rows[f"{quantity}: largest over the set-ups"]
        assert 0 < lo < hi
    # how the depth is sampled moves the depth error by a large factor
    dz = rows["<|dz|>: largest over the set-ups"] / rows["<|dz|>: smallest over the set-ups"]
    assert dz > 1.5


def _varied_row(label, name):
    """The table row whose set-ups are varied: Meta-PSOM (9.2) or direct T-PSOM (9.3), noisy."""
    kind = "T-PSOM with Meta-PSOM" if name == "table-9.2" else "directly trained T-PSOM"
    return label == f"{kind}, +-1 pixel noise"


@pytest.mark.parametrize("name, marker", [("table-9.2", "camera set-ups"),
                                          ("table-9.3", "camera set-ups")])
def test_visuomotor_set_up_rows_span_the_camera_geometries(name, marker):
    result = registry()[name].run(Context(quick=True))
    rows = [r for r in result.rows if marker in r.label]
    assert rows and all(r.book is None for r in rows)
    by_quantity = {r.quantity: r.measured for r in rows}
    smallest = {q.split(": smallest")[0]: v for q, v in by_quantity.items() if ": smallest" in q}
    assert len(smallest) >= 2
    for quantity, lo in smallest.items():
        hi = by_quantity[f"{quantity}: largest over the set-ups"]
        assert 0 < lo < hi  # the geometry moves every quantity
        inside_q, inside = next((q, v) for q, v in by_quantity.items()
                                if q.startswith(quantity) and "inside the range" in q)
        book = float(inside_q.split("book value ")[1].split()[0])
        assert book == next(r.book for r in result.rows if r.quantity == quantity
                            and r.book is not None and _varied_row(r.label, name))
        assert inside == float(lo <= book <= hi)
