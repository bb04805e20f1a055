"""psom's search (the C++ core, the only one in psom) against the NumPy reference of its
rules in tests/reference_engine.py: the same steps and decisions, values to rounding."""

import warnings
from pathlib import Path

import numpy as np
import pytest

import psom
import reference_engine as reference
from psom import PSOM
from psom._search import SearchOptions, ranked_nodes
from psom.errors import ModelTypeError, OptionError



def agree(model, X, metric=None, rtol=1e-9, s0=None, **options):
    """One search of X by the reference and by psom (no restarts: they run the same search
    again from other starts): same steps, same decisions, values equal to rounding."""
    a = reference.complete(model, X, metric, s0=s0, **options)
    b = model.complete(X, metric, s0=s0, retries=0, **options)
    np.testing.assert_array_equal(b.iterations, a.iterations)
    np.testing.assert_array_equal(b.converged, a.converged)
    np.testing.assert_array_equal(b.extrapolated, a.extrapolated)
    np.testing.assert_array_equal(b.status, a.status)
    np.testing.assert_allclose(b.residual, a.residual, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(b.s, a.s, rtol=rtol, atol=1e-10)
    np.testing.assert_allclose(b.x, a.x, rtol=rtol, atol=1e-10)
    np.testing.assert_allclose(b.w, a.w, rtol=rtol, atol=1e-10)
    np.testing.assert_allclose(b.cost, a.cost, rtol=1e-6, atol=1e-20)
    return a, b


def same_to_rounding(a, b):
    """The same decisions (steps, statuses) and values equal to rounding: what a query's
    result may differ by when the batch around it changes (its GEMMs have other rows)."""
    for field in ("iterations", "converged", "extrapolated", "status"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    for field in ("x", "s", "w", "cost", "residual"):
        np.testing.assert_allclose(getattr(a, field), getattr(b, field), rtol=1e-12,
                                   atol=1e-14)


def random_model(shape, d, seed):
    """A smooth random manifold on unequal, partly Chebyshev axes."""
    rng = np.random.default_rng(seed)
    axes = [psom.nodes.chebyshev(n) if i % 2 else psom.nodes.equidistant(n, 0.0, 2.0)
            for i, n in enumerate(shape)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    mix = rng.normal(size=(len(shape), d))
    W = np.tanh(grid @ mix) + 0.1 * rng.normal(size=tuple(shape) + (d,))
    return PSOM(W, axes)


@pytest.mark.parametrize("shape", [(5,), (4, 6), (3, 4, 5), (3, 3, 2, 4)])
def test_the_core_agrees_with_the_reference_on_random_manifolds_with_per_query_inputs(shape):
    d = len(shape) + 3
    model = random_model(shape, d, seed=len(shape))
    rng = np.random.default_rng(7)
    S = np.stack([rng.uniform(a[0], a[-1], 120) for a in model.nodes], axis=1)
    full = model(S)
    weights = (rng.random((120, d)) < 0.6) * rng.uniform(0.5, 2.0, (120, d))
    weights[np.arange(120), rng.integers(0, d, 120)] = 1.0  # at least one input each
    X = np.where(weights > 0, full + 0.01 * rng.normal(size=full.shape), np.nan)
    a, _ = agree(model, X, weights)
    assert a.converged.mean() > 0.9


def test_the_core_agrees_with_the_reference_on_the_puma_6dof_in_small_and_large_batches():
    from psom.tasks.puma import inverse_6dof_problem

    model, problem = inverse_6dof_problem(3, "equidistant")
    X = problem.queries(problem.sample_angles(800, np.random.default_rng(3)))
    # The bounded Puma lattice has twin nodes (theta5 = 0 makes theta4 and theta6
    # interchangeable) whose distances to a query are equal up to the rounding of their
    # sums, which the core (fused multiply-adds) and NumPy round apart: 10 of these 800
    # queries. Both searches start from the core's ranking (psom's default starts).
    s0 = model.ranked_starts(X, np.where(np.isnan(X), 0.0, model.metric_weights), 0,
                             SearchOptions().validate())
    small = model.complete(X[:40], retries=0)
    a, b = agree(model, X, s0=s0)
    same_to_rounding(b[:40], small)
    assert not a.converged.all()  # the theta5 = 0 border: some queries hit max_iter


@pytest.mark.parametrize("options", [{"max_iter": 1}, {"max_iter": 2}, {"margin": None},
                                     {"xtol": 1e-8, "ftol": 1e-14}, {"border_shift": False},
                                     {"lambda0": 1.0}])
def test_the_core_agrees_with_the_reference_under_each_search_option(options):
    model = random_model((4, 5, 3), 6, seed=11)
    rng = np.random.default_rng(12)
    S = np.stack([rng.uniform(a[0], a[-1], 60) for a in model.nodes], axis=1)
    X = np.concatenate([np.full((60, 3), np.nan), model(S)[:, 3:]], axis=1)
    agree(model, X, **options)


def test_the_core_agrees_with_the_reference_from_explicit_start_points_outside_the_box():
    model = random_model((4, 4), 4, seed=5)
    rng = np.random.default_rng(6)
    X = np.concatenate([np.full((30, 2), np.nan), rng.normal(size=(30, 2))], axis=1)
    agree(model, X, s0=rng.uniform(-3, 3, (30, 2)), margin=1.0)


@pytest.mark.parametrize("given", [[3, 4], [0, 1, 2], [0, 3, 4], [2, 3, 4]],
                         ids=["inverse", "forward", "mixed", "one parameter given"])
def test_parameter_components_are_copied_from_s_only_where_the_weights_hold_them(given):
    """A parameter component (a node coordinate at every node, as from_function makes
    them) interpolates its axis exactly: the core copies s into it instead of
    evaluating it. Where the weights stop holding the coordinate (one node moved, as
    on-line learning moves them), it evaluates the component again."""
    exact = PSOM.from_function(lambda q: np.stack([np.sin(q[:, 0]) * q[:, 2] + q[:, 1],
                                                   np.cos(q[:, 1]) + q[:, 0] * q[:, 2]], 1),
                               [(0.0, 2.0), (-1.0, 1.0), (0.5, 1.5)], [4, 3, 5],
                               spacing="chebyshev")
    axes = exact.nodes
    moved = exact.weights.copy()
    moved[1, 2, 3, 0] += 1e-3
    rng = np.random.default_rng(21)
    S = np.stack([rng.uniform(a[0], a[-1], 80) for a in axes], axis=1)
    for model, copies in ((exact, True), (PSOM(moved, axes), False)):
        X = np.full((80, 5), np.nan)
        X[:, given] = model(S)[:, given]
        a, b = agree(model, X)
        held = [c for c in range(3) if c not in given]   # parameter components not given
        if copies:
            np.testing.assert_array_equal(b.x[:, held], b.s[:, held])
            np.testing.assert_array_equal(b.w[:, :3], b.s)
        else:
            assert np.abs(b.w[:, 0] - b.s[:, 0]).max() > 1e-9


def test_exact_node_queries_stop_at_their_node():
    model = random_model((3, 4, 5), 5, seed=2)
    X = model.flat_weights.copy()
    X[:, :3] = np.nan
    r = model.complete(X)
    assert r.converged.all() and (r.iterations == 0).all()
    np.testing.assert_allclose(r.w, model.flat_weights, atol=1e-12)


def test_threads_and_batches_change_results_by_rounding_only():
    model = random_model((3, 4, 5), 6, seed=8)
    rng = np.random.default_rng(9)
    S = np.stack([rng.uniform(a[0], a[-1], 500) for a in model.nodes], axis=1)
    X = np.concatenate([np.full((500, 3), np.nan), model(S)[:, 3:]], axis=1)
    one = model.complete(X, chunk_size=100)
    two = model.complete(X, chunk_size=100, workers=2)
    same_to_rounding(two, one)
    singles = [model.complete(X[i:i + 1]) for i in range(20)]
    same_to_rounding(psom.Completion.concatenate(singles), one[:20])


def test_the_same_batch_gives_the_same_bits():
    model = random_model((3, 4, 5), 6, seed=8)
    rng = np.random.default_rng(10)
    S = np.stack([rng.uniform(a[0], a[-1], 300) for a in model.nodes], axis=1)
    X = np.concatenate([np.full((300, 3), np.nan), model(S)[:, 3:]], axis=1)
    for workers in (1, 2):
        first = model.complete(X, chunk_size=100, workers=workers)
        again = model.complete(X, chunk_size=100, workers=workers)
        for field in first.field_names:
            np.testing.assert_array_equal(getattr(again, field), getattr(first, field))


def test_ranked_nodes_are_the_cores_ranking_and_break_ties_by_index():
    rng = np.random.default_rng(4)
    nodes, x = rng.normal(size=(60, 4)), rng.normal(size=(9, 4))
    p = rng.uniform(0.5, 2.0, (9, 4))
    index, dist = ranked_nodes(nodes, x, p, 5)
    table = np.sum(p[:, None, :] * (x[:, None, :] - nodes[None]) ** 2, axis=2)
    np.testing.assert_array_equal(index, np.argsort(table, axis=1, kind="stable")[:, :5])
    np.testing.assert_allclose(dist, np.sort(table, axis=1)[:, :5], rtol=1e-12)
    np.testing.assert_array_equal(index[:, 0], reference._nearest(nodes, x, p)[0])
    twins = np.repeat(nodes[:3], 2, axis=0)  # nodes 2j and 2j + 1 coincide
    index, _ = ranked_nodes(twins, twins[[5, 2]], np.ones((2, 4)), 2)
    np.testing.assert_array_equal(index, [[4, 5], [2, 3]])
    # a target whose squared distances overflow is ranked in p / f^2, as the core's start
    big = nodes * 1e152  # distinct at the scale of the targets
    far = np.array([[1.2e154, 1.2e154, 0.0, 0.0], [-1.2e154, 0.0, 1.2e154, 0.0]])
    index, dist = ranked_nodes(big, far, np.ones((2, 4)), 3)
    np.testing.assert_array_equal(index[:, 0], reference._nearest(big, far, np.ones((2, 4)))[0])
    f = psom._rules.distance_scale(far, np.ones((2, 4)))[:, None, None]
    r = far[:, None, :] - big[None]
    table = np.sum(1 / f / f * r * r, axis=2)  # in p / f^2: finite
    np.testing.assert_array_equal(index, np.argsort(table, axis=1, kind="stable")[:, :3])
    assert np.isinf(dist).all()  # reported in the metric p: they overflow there
    with pytest.raises(ValueError, match="count"):
        ranked_nodes(nodes, x, p, 61)


@pytest.mark.parametrize("count", [1, 3, 17, 40])
def test_ranked_nodes_on_many_nodes_with_ties_are_the_brute_force_ranking(count):
    """The one-pass ranking (distances compared as they are formed, blocks of nodes skipped
    where none may enter) chooses what a full stable sort of every distance chooses: on a
    lattice of small integers most distances are exactly equal, across block boundaries
    and in the tail, and the lower index ranks first; in the overflow metric too."""
    rng = np.random.default_rng(21)
    nodes = rng.integers(-2, 3, (1037, 3)).astype(float)  # 1037 = 64 blocks of 16 + 13
    nodes[[15, 16, 1030]] = nodes[3]  # twins of node 3 across a block border and in the tail
    halves = rng.integers(-2, 3, (30, 3)) + rng.choice([0.0, 0.5], (30, 3))
    x = np.vstack([nodes[[3, 1036]], halves])
    p = rng.choice([0.5, 1.0, 2.0], x.shape)  # every distance exact: ties are exact ties
    table = np.sum(p[:, None, :] * (x[:, None, :] - nodes[None]) ** 2, axis=2)
    index, dist = ranked_nodes(nodes, x, p, count)
    np.testing.assert_array_equal(index, np.argsort(table, axis=1, kind="stable")[:, :count])
    np.testing.assert_array_equal(dist, np.sort(table, axis=1)[:, :count])
    twins = np.flatnonzero((nodes == nodes[3]).all(axis=1))  # distance 0 to query 0
    assert {3, 15, 16, 1030} <= set(twins.tolist())
    n = min(count, twins.size)
    np.testing.assert_array_equal(index[0, :n], twins[:n])
    big, far = nodes * 1e152, x * 1e154  # distances overflow in p: ranked in p / f^2
    index, _ = ranked_nodes(big, far, p, count)
    f = psom._rules.distance_scale(far, p)[:, None, None]
    r = far[:, None, :] - big[None]
    scaled = np.sum(p[:, None, :] / f / f * r * r, axis=2)
    np.testing.assert_array_equal(index, np.argsort(scaled, axis=1, kind="stable")[:, :count])


@pytest.mark.parametrize("A, g", [
    (np.zeros((3, 3)), np.array([1.0, -2.0, 0.5])),  # nothing depends on s
    # s_2 moves nothing and the damping of its zero row underflows
    (1e-300 * np.array([[2.0, 1.0, 0.0], [1.0, 3.0, 0.0], [0.0, 0.0, 0.0]]),
     1e-300 * np.array([1.0, 2.0, 0.0]))])
def test_singular_step_is_the_minimum_norm_solution(A, g):
    from psom import _core

    delta = np.empty(3)
    _core.damped_step(A, g, 1e-15, delta)
    want = reference._damped_solve(A[None], g[None], np.array([1e-15]), np.eye(3))[0]  # pinv
    np.testing.assert_allclose(delta, want, rtol=1e-12, atol=0)


@pytest.mark.parametrize("engine", ["auto", "numpy", "compiled"])
def test_the_engine_option_warns_and_the_core_runs(engine):
    """engine= is deprecated and ignored: it warns (naming the caller's line, so psom's own
    code never trips the suite's error filter) and the answer is the core's, through every
    way options reach the search."""
    model = random_model((5, 4), 3, seed=1)
    local = psom.LocalPSOM(model.weights, model.nodes, subgrid=3)
    x = np.array([0.5, 0.5, np.nan])
    calls = {
        "complete": lambda m: m.complete(x, engine=engine),
        "full Hessian": lambda m: m.complete(x, hessian="full", engine=engine),
        "mapping": lambda m: m.mapping([0, 1], [2], engine=engine)(x[:2]),
        "search_options": lambda m: m.search_options(engine=engine),
        "SearchOptions": lambda m: SearchOptions(engine=engine).validate(),
        "solutions": lambda m: m.solutions(x, engine=engine),
    }
    for model_ in (model, local):
        for name, call in calls.items():
            with pytest.warns(DeprecationWarning, match="C\\+\\+ core") as caught:
                call(model_)
            assert {Path(w.filename).name for w in caught} == {Path(__file__).name}, name
        plain = model_.complete(x)
        with pytest.warns(DeprecationWarning):
            ignored = model_.complete(x, engine=engine)
        for field in plain.field_names:
            np.testing.assert_array_equal(getattr(ignored, field), getattr(plain, field))
    with pytest.warns(DeprecationWarning):
        inverse = model.mapping([0, 1], [2], engine=engine)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # warned once, when the mapping was made
        inverse(x[:2])
        SearchOptions().validate()  # the default warns nothing
    with pytest.raises(OptionError, match="engine must be one of"):
        model.complete(x, engine="gpu")


def test_dask_warns_once_for_the_engine_option():
    da = pytest.importorskip("dask.array")
    import psom.dask

    model = random_model((5, 4), 3, seed=1)
    X = np.tile([0.5, 0.5, np.nan], (8, 1))
    with pytest.warns(DeprecationWarning) as caught:
        r = psom.dask.complete(model, da.from_array(X, chunks=(2, 3)), engine="numpy")
        r.s.compute()
    assert len([w for w in caught if issubclass(w.category, DeprecationWarning)]) == 1
    np.testing.assert_array_equal(r.s.compute(), model.complete(X).s)


def test_psom_holds_one_search_the_reference_is_in_the_tests():
    """The NumPy search loop left psom: the C++ core is the only search in src, and the
    NumPy statement of its rules lives in this test suite alone."""
    import psom._rules
    import psom._search

    for name in ("_numpy_search", "_WorkingSet", "_Results", "_lm_step", "_damped_solve",
                 "_take_final_steps", "compiled_module", "SearchedEvaluator"):
        assert not hasattr(psom._search, name), name
    for name in ("held_axes", "free_axes"):
        assert not hasattr(psom._rules, name), name
    src = Path(psom.__file__).resolve().parent
    for path in src.rglob("*.py"):
        text = path.read_text()
        for marker in ("def _numpy_search", "class _WorkingSet", "class _FrozenWindows",
                       "def _window_rounds", 'engine == "numpy"'):
            assert marker not in text, (path, marker)
    assert "def _numpy_search" in Path(reference.__file__).read_text()
    # the reference reads psom through its public protocol only (test_protocol's checker:
    # no private member of psom's objects, no private name imported)
    from test_protocol import _reaches

    path = Path(reference.__file__)
    assert _reaches("_search", path.read_text(), path.name) == []
    with pytest.raises(ModelTypeError, match="overrides PSOM.search"):
        psom._search.levenberg_marquardt(object(), np.zeros((1, 1)), np.ones((1, 1)),
                                         np.zeros((1, 1)), np.ones(1), -np.ones(1), np.ones(1),
                                         SearchOptions().validate())


@pytest.mark.parametrize("shape", [(5,), (4, 6), (3, 4, 5), (3, 3, 2, 4)])
def test_the_core_agrees_with_the_reference_with_the_full_hessian(shape):
    d = len(shape) + 2
    model = random_model(shape, d, seed=20 + len(shape))
    rng = np.random.default_rng(21)
    S = np.stack([rng.uniform(a[0], a[-1], 80) for a in model.nodes], axis=1)
    X = np.concatenate([np.full((80, len(shape)), np.nan), model(S)[:, len(shape):]], axis=1)
    X[:, len(shape):] += 0.02 * rng.normal(size=(80, d - len(shape)))  # off the manifold
    # the same steps and decisions; values to rounding, amplified where the full Hessian
    # (which need not be positive definite) is nearly singular: rtol 1e-8 as for Local-PSOMs
    a, b = agree(model, X, rtol=1e-8, hessian="full")
    assert a.converged.mean() > 0.9


@pytest.mark.parametrize("subgrid, selection", [(3, "centred"), (2, "shift"), (4, "shift"),
                                                (3, "lower"), (3, "upper")])
def test_the_core_agrees_with_the_reference_on_local_psoms(subgrid, selection):
    base = random_model((7, 6, 5), 6, seed=13)
    local = psom.LocalPSOM(base.weights, base.nodes, subgrid=subgrid, selection=selection)
    rng = np.random.default_rng(14)
    S = np.stack([rng.uniform(a[0], a[-1], 150) for a in local.nodes], axis=1)
    X = np.concatenate([np.full((150, 3), np.nan), base(S)[:, 3:]], axis=1)
    a, b = agree(local, X, rtol=1e-8)
    assert a.success.sum() >= 30  # the comparison covers matched answers
    agree(local, X[:40], s0=S[:40] + 0.05, rtol=1e-8)  # windows selected from s0


@pytest.mark.parametrize("subgrid, selection", [(3, "centred"), (2, "shift"), (4, "shift"),
                                                (3, "lower"), (3, "upper")])
def test_the_core_agrees_with_the_reference_on_local_psoms_with_the_full_hessian(subgrid,
                                                                                 selection):
    """LocalPSOM.complete(hessian="full") runs in C++ (psom::LocalSearch with the full-Hessian
    rule of psom::levenberg_marquardt) and takes the NumPy reference's steps and decisions."""
    base = random_model((7, 6, 5), 6, seed=13)
    local = psom.LocalPSOM(base.weights, base.nodes, subgrid=subgrid, selection=selection)
    rng = np.random.default_rng(14)
    S = np.stack([rng.uniform(a[0], a[-1], 150) for a in local.nodes], axis=1)
    X = np.concatenate([np.full((150, 3), np.nan), base(S)[:, 3:]], axis=1)
    a = reference.complete(local, X, hessian="full")
    b = local.complete(X, hessian="full", retries=0)
    gauss_newton = local.complete(X, retries=0)
    assert (gauss_newton.iterations != b.iterations).mean() > 0.5  # another rule ran
    for field in ("iterations", "converged", "extrapolated", "status"):
        np.testing.assert_array_equal(getattr(b, field), getattr(a, field))
    # determined queries (matched: the inputs fix s* on the manifold) to rounding
    ok = a.status == psom.Status.MATCHED
    assert ok.sum() >= 30
    np.testing.assert_allclose(b.s[ok], a.s[ok], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(b.w[ok], a.w[ok], rtol=1e-10, atol=1e-12)
    # the others stop at a residual minimum, where the full Hessian (not positive definite)
    # is nearly singular and the same steps' rounding is amplified (seen: 2e-9 in s ~ 1)
    np.testing.assert_allclose(b.s, a.s, rtol=0, atol=1e-8)
    np.testing.assert_allclose(b.residual, a.residual, rtol=1e-6, atol=1e-12)


def test_a_free_parameter_stays_at_its_start_in_the_reference_and_the_core():
    """Book Sect. 6.2 (issue 20 item 4): a parameter the given components do not determine
    stays where the search started, MATCHED, in the reference and in the core alike."""
    def f(q):
        return np.c_[np.cos(q[:, 0]) + q[:, 1], np.sin(q[:, 0]) * q[:, 1]]

    model = PSOM.from_function(lambda q: np.c_[f(q), 0 * q[:, 2]], [(0, 1), (0.5, 1.5), (0, 1)],
                               [4, 4, 4])
    q = np.random.default_rng(3).uniform([0, 0.5, 0], [1, 1.5, 1], (200, 3))
    X = np.full((200, 6), np.nan)
    X[:, 3:5] = f(q)
    s0 = np.c_[q[:, :2], np.linspace(0.1, 0.9, 200)]
    for start in (s0, None):
        a, b = agree(model, X, s0=start, rtol=1e-8)
        assert (a.status == psom.Status.MATCHED).all()
        want = s0[:, 2] if start is not None else reference.start_points(
            model, X[:, 3:5], np.broadcast_to(model.metric_weights[3:5], (200, 2)), [3, 4])[:, 2]
        np.testing.assert_array_equal(a.s[:, 2], want)
        np.testing.assert_allclose(b.s[:, 2], want, rtol=0, atol=1e-12)
