"""psom's C++ core (psom._core, cpp/include/psom): its rules, its evaluation, and the
determinism of its batches."""


import numpy as np
import pytest

import psom
from psom import PSOM, Status, _core
from psom import _rules as rules
from psom._compiled import _basis_tables


def test_the_header_mirrors_every_constant_of_psom_rules():
    names = [n for n in rules.__all__ if n.isupper()]
    assert sorted(names) == sorted(_core.rules)
    for name in names:
        assert _core.rules[name] == getattr(rules, name), name


def random_model(shape, d, seed):
    rng = np.random.default_rng(seed)
    axes = [psom.nodes.chebyshev(n) if i % 2 else psom.nodes.equidistant(n, 0.0, 2.0)
            for i, n in enumerate(shape)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    W = np.tanh(grid @ rng.normal(size=(len(shape), d))) + 0.1 * rng.normal(
        size=tuple(shape) + (d,))
    return PSOM(W, axes)


def core_evaluate(evaluator, S):
    nodes, bary, diff, _, counts = _basis_tables(evaluator)
    B, m, k = S.shape[0], S.shape[1], evaluator.k
    w, Jt = np.empty((B, k)), np.empty((B, m * k))
    _core.evaluate(nodes, bary, diff, counts, np.ascontiguousarray(evaluator.packed_weights), k,
                   np.ascontiguousarray(S), w, Jt)
    return w, Jt.reshape(B, m, k).transpose(0, 2, 1)  # J (B, k, m)


@pytest.mark.parametrize("shape", [(5,), (4, 6), (3, 4, 5), (3, 3, 2, 4)])
def test_evaluation_equals_the_numpy_evaluator_and_its_derivatives_finite_differences(shape):
    model = random_model(shape, 4, seed=len(shape))
    ev = model._evaluator(np.arange(model.d))
    rng = np.random.default_rng(1)
    # inside the node box, on nodes, and outside it (the product form)
    S = np.stack([rng.uniform(a[0] - 0.3, a[-1] + 0.3, 40) for a in model.nodes], axis=1)
    S[:5] = [[a[i % a.size] for a in model.nodes] for i in range(5)]
    w, J = core_evaluate(ev, S)
    want_w, want_J = ev.value_and_jacobian(S)
    np.testing.assert_allclose(w, want_w, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(J, want_J, rtol=1e-10, atol=1e-10)
    # central differences, step h: error O(h^2 w''') + O(eps / h)
    h = 1e-6
    for v in range(S.shape[1]):
        up, down = S.copy(), S.copy()
        up[:, v] += h
        down[:, v] -= h
        fd = (core_evaluate(ev, up)[0] - core_evaluate(ev, down)[0]) / (2 * h)
        np.testing.assert_allclose(J[:, :, v], fd, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("shape", [(5,), (4, 6), (3, 4, 5), (3, 3, 2, 4)])
def test_second_derivatives_equal_the_numpy_evaluator_and_finite_differences(shape):
    model = random_model(shape, 3, seed=10 + len(shape))
    ev = model._evaluator(np.arange(model.d))
    rng = np.random.default_rng(11)
    S = np.stack([rng.uniform(a[0] - 0.3, a[-1] + 0.3, 30) for a in model.nodes], axis=1)
    S[:4] = [[a[i % a.size] for a in model.nodes] for i in range(4)]
    nodes, bary, diff, diff2, counts = _basis_tables(ev)
    B, m, k = S.shape[0], S.shape[1], ev.k
    w, Jt, H = np.empty((B, k)), np.empty((B, m * k)), np.empty((B, m * m * k))
    _core.evaluate_hessian(nodes, bary, diff, diff2, counts,
                           np.ascontiguousarray(ev.packed_weights), k, S, w, Jt, H)
    H = H.reshape(B, m, m, k).transpose(0, 3, 1, 2)  # (B, k, m, m)
    want_w, want_J, want_H = ev.value_jacobian_hessian(S)
    np.testing.assert_allclose(w, want_w, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(Jt.reshape(B, m, k).transpose(0, 2, 1), want_J, rtol=1e-10,
                               atol=1e-10)
    np.testing.assert_allclose(H, want_H, rtol=1e-9, atol=1e-9)
    # the value is the same sum in the same order whatever else is evaluated: the same bits
    # with derivatives, with the Hessian and alone (the completion relies on it when it
    # takes w(s*) from the search's last evaluation)
    np.testing.assert_array_equal(w, core_evaluate(ev, S)[0])
    alone = np.empty((B, k))
    _core.evaluate(nodes, bary, diff, counts, np.ascontiguousarray(ev.packed_weights), k, S,
                   alone, np.empty((B, 0)))
    np.testing.assert_array_equal(alone, w)
    h = 1e-5  # central differences of the Jacobian
    for v in range(m):
        up, down = S.copy(), S.copy()
        up[:, v] += h
        down[:, v] -= h
        fd = (core_evaluate(ev, up)[1] - core_evaluate(ev, down)[1]) / (2 * h)  # (B, k, m)
        np.testing.assert_allclose(H[:, :, :, v], fd, rtol=1e-5, atol=1e-5)


def free_parameter_model():
    """y depends on q1 only: given y, q2 is free (every q2 fits equally well)."""
    return PSOM.from_function(lambda q: np.sin(q[..., :1]) + 0.3 * q[..., :1] ** 2,
                              [(0.0, 1.5), (-1.0, 1.0)], [5, 4], names=["q1", "q2", "y"])


def test_a_free_parameter_stays_where_the_search_started_and_the_query_matches():
    model = free_parameter_model()
    rng = np.random.default_rng(2)
    q1 = rng.uniform(0.05, 1.45, 300)
    y = model(np.c_[q1, np.zeros(300)])[:, 2]
    X = np.c_[np.full((300, 2), np.nan), y]
    got = model.complete(X)
    assert (got.status == Status.MATCHED).all()
    np.testing.assert_allclose(got.s[:, 0], q1, atol=1e-6)
    # the start: of the equally near nodes along q2 the first (ties to the lower index),
    # moved inward by Eq. 5.2; no step ever moves q2 (a zero column of the Jacobian gets
    # no step: least norm), so q2 is exactly that start
    a = model.nodes[1]
    assert np.all(got.s[:, 1] == a[0] + rules.border_shifts(a)[0])
    # identically in every batching and with any workers
    for chunk in (1, 7, 64):
        parts = [model.complete(X[i:i + chunk])
                 for i in range(0, 300, chunk)]
        np.testing.assert_array_equal(np.concatenate([p.status for p in parts]), got.status)
        np.testing.assert_array_equal(np.concatenate([p.s[:, 1] for p in parts]), got.s[:, 1])
    many = model.mapping(["y"], ["q1", "q2"], workers=2, chunk_size=8)
    values, result = many(y[:, None], full_output=True)
    np.testing.assert_array_equal(result.status, got.status)
    np.testing.assert_array_equal(values[:, 1], got.s[:, 1])


def test_the_same_batch_with_the_same_workers_gives_the_same_bits_and_batchings_agree():
    model = random_model((4, 5, 3), 6, seed=3)
    rng = np.random.default_rng(4)
    S = np.stack([rng.uniform(a[0], a[-1], 400) for a in model.nodes], axis=1)
    X = np.concatenate([np.full((400, 3), np.nan), model(S)[:, 3:]], axis=1)
    inverse = model.mapping([3, 4, 5], [0, 1, 2], workers=3, chunk_size=16)
    inputs = np.ascontiguousarray(X[:, 3:])
    first, r1 = inverse(inputs, full_output=True)
    again, r2 = inverse(inputs, full_output=True)
    np.testing.assert_array_equal(first, again)
    np.testing.assert_array_equal(r1.cost, r2.cost)
    single = np.array([inverse(row, full_output=True)[0] for row in inputs[:50]])
    np.testing.assert_allclose(single, first[:50], rtol=1e-12, atol=1e-14)
    serial = model.mapping([3, 4, 5], [0, 1, 2], workers=1)
    values, r3 = serial(inputs, full_output=True)
    np.testing.assert_array_equal(r3.status, r1.status)
    np.testing.assert_allclose(values, first, rtol=1e-12, atol=1e-14)


def test_the_core_refuses_tables_of_the_wrong_shape():
    model = random_model((4, 4), 3, seed=5)
    ev = model._evaluator([0, 1])
    nodes, bary, diff, _, counts = _basis_tables(ev)
    w, Jt = np.empty((1, 2)), np.empty((1, 4))
    with pytest.raises(ValueError, match="packed weights"):
        _core.evaluate(nodes, bary, diff, counts, np.zeros((2, 2)), 2, np.zeros((1, 2)), w, Jt)
    with pytest.raises(TypeError):  # an output array must be float64 as it is: no copy
        _core.evaluate(nodes, bary, diff, counts, np.ascontiguousarray(ev.packed_weights), 2,
                       np.zeros((1, 2)), w.astype(np.float32), Jt)


def test_the_type_stub_names_everything_the_module_binds():
    """src/psom/_core.pyi (for mypy; regenerate it with
    ``python -m nanobind.stubgen -m psom._core -o src/psom/_core.pyi``) is complete."""
    import ast
    from pathlib import Path

    stub = ast.parse((Path(psom.__file__).parent / "_core.pyi").read_text())
    names = {node.name for node in stub.body if isinstance(node, (ast.FunctionDef, ast.ClassDef))}
    names |= {target.id for node in stub.body if isinstance(node, (ast.Assign, ast.AnnAssign))
              for target in (node.targets if isinstance(node, ast.Assign) else [node.target])
              if isinstance(target, ast.Name)}
    assert {n for n in dir(_core) if not n.startswith("_")} <= names


@pytest.mark.parametrize("border_shift", [True, False])
def test_the_start_table_changes_no_bit(border_shift):
    """The tabulated first evaluation of the default starts is the evaluation itself."""
    model = random_model((4, 3, 5), 5, seed=6)
    rng = np.random.default_rng(7)
    S = np.stack([rng.uniform(a[0], a[-1], 200) for a in model.nodes], axis=1)
    S[:20] = [[a[i % a.size] for a in model.nodes] for i in range(20)]  # node hits: exact
    X = np.ascontiguousarray(model(S)[:, 2:])
    opts = model.search_options(border_shift=border_shift)
    plain = model.compiled_completion([2, 3, 4], opts, batch=1)
    tabled = model.compiled_completion([2, 3, 4], opts, batch=np.inf)
    assert not plain.start_table and tabled.start_table
    metric = np.ascontiguousarray(model.metric_weights[[2, 3, 4]][None, :])
    np.testing.assert_array_equal(tabled.run(X, metric), plain.run(X, metric))


@pytest.mark.parametrize("subgrid, selection, hessian", [
    (3, "centred", "gauss-newton"), (2, "shift", "gauss-newton"), (4, "shift", "gauss-newton"),
    (3, "lower", "gauss-newton"), (3, "upper", "gauss-newton"), (3, "centred", "full"),
    (2, "shift", "full"), (3, "upper", "full")])
def test_the_cpp_local_completion_answers_as_local_psom_complete(subgrid, selection, hessian):
    """psom::LocalCompletion (for C++ callers: plain arrays in, bases built in C++) gives
    LocalPSOM.complete's statuses and iterations, and its values to rounding, with either
    Hessian."""
    base = random_model((7, 6, 5), 6, seed=13)
    local = psom.LocalPSOM(base.weights, base.nodes, subgrid=subgrid, selection=selection)
    rng = np.random.default_rng(14)
    S = np.stack([rng.uniform(a[0], a[-1], 150) for a in local.nodes], axis=1)
    X = np.concatenate([np.full((150, 3), np.nan), base(S)[:, 3:]], axis=1)
    want = local.complete(X, retries=0, hessian=hessian)  # one start
    opts = local.search_options(hessian=hessian)
    lower, upper = local.search_box(opts)
    n_max = max(a.size for a in local.nodes)
    nodes = np.zeros((3, n_max))
    for v, a in enumerate(local.nodes):
        nodes[v, :a.size] = a
    inputs = np.array([3, 4, 5], dtype=np.int64)
    core = _core.LocalCompletion(
        nodes, np.array([a.size for a in local.nodes], dtype=np.int64),
        np.array(local.subgrid, dtype=np.int64), {"centred": 0, "shift": 1, "lower": 2,
                                                  "upper": 3}[selection],
        np.ascontiguousarray(local.weights.reshape(-1, local.d)), inputs,
        np.ascontiguousarray(local.domain[:, 0]), np.ascontiguousarray(local.domain[:, 1]),
        lower, upper, np.ascontiguousarray(local.metric_weights[inputs]), opts.max_iter,
        opts.xtol, opts.ftol, opts.lambda0, opts.residual_tol, hessian == "full")
    rows = np.empty((150, core.width))
    core.run(np.ascontiguousarray(X[:, 3:]), np.ascontiguousarray(
        np.broadcast_to(local.metric_weights[inputs], (150, 3))), rows)
    d, m = local.d, local.m
    stats = rows[:, 2 * d + m:]
    np.testing.assert_array_equal(stats[:, 5], want.status)
    np.testing.assert_array_equal(stats[:, 1], want.iterations)
    np.testing.assert_array_equal(stats[:, 2] != 0, want.converged)
    np.testing.assert_allclose(rows[:, d:d + m], want.s, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(rows[:, :d], want.x, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(stats[:, 4], want.residual, rtol=1e-6, atol=1e-12)
    assert (want.status == Status.MATCHED).sum() >= 30


def test_the_cpp_local_completion_starts_on_the_node_ranked_in_the_overflow_metric():
    """psom::LocalCompletion starts from the node psom._search.ranked_nodes ranks first (the
    one rule of every start): for targets whose squared distances overflow, the node nearest
    in p / f^2, not the first of equally infinite distances."""
    from psom._search import ranked_nodes

    base = random_model((7, 6, 5), 6, seed=13)
    local = psom.LocalPSOM(base.weights * 1e152, base.nodes, subgrid=3)
    rng = np.random.default_rng(3)
    X = rng.choice([-1.5e154, 1.5e154], (40, 3))  # every squared distance overflows in p
    P = np.ones((40, 3))
    inputs = np.array([3, 4, 5], dtype=np.int64)
    opts = local.search_options()
    lower, upper = local.search_box(opts)
    nodes = np.zeros((3, max(a.size for a in local.nodes)))
    for v, a in enumerate(local.nodes):
        nodes[v, :a.size] = a
    core = _core.LocalCompletion(
        nodes, np.array([a.size for a in local.nodes], dtype=np.int64),
        np.array(local.subgrid, dtype=np.int64), 0,
        np.ascontiguousarray(local.weights.reshape(-1, local.d)), inputs,
        np.ascontiguousarray(local.domain[:, 0]), np.ascontiguousarray(local.domain[:, 1]),
        lower, upper, np.ones(3), 0, opts.xtol, opts.ftol, opts.lambda0, opts.residual_tol,
        False)  # max_iter 0: the row's s is the start
    rows = np.empty((40, core.width))
    core.run(np.ascontiguousarray(X), P, rows)
    first, _ = ranked_nodes(local.flat_weights[:, inputs], X, P, 1)
    want = np.stack([a[i] for a, i in zip(local.nodes, np.unravel_index(first[:, 0],
                                                                          local.shape))], axis=1)
    assert np.unique(first).size > 5  # distinct starts, not node 0 everywhere
    np.testing.assert_array_equal(rows[:, local.d:local.d + local.m], want)


@pytest.mark.parametrize("subgrid, selection", [(3, "centred"), (2, "shift"), (3, "lower"),
                                                (3, "upper")])
def test_the_compiled_local_psom_walks_its_windows_in_one_cpp_call(monkeypatch, subgrid,
                                                                   selection):
    """LocalPSOM.complete hands every query and every round of the window
    walk to C++ at once (no Python loop over rounds, for the centred rule too), and the
    window C++ answers on is the one s* selects: w is model(s*)."""
    base = random_model((7, 6, 5), 6, seed=13)
    local = psom.LocalPSOM(base.weights, base.nodes, subgrid=subgrid, selection=selection)
    rng = np.random.default_rng(17)
    S = np.stack([rng.uniform(a[0], a[-1], 120) for a in local.nodes], axis=1)
    X = np.concatenate([np.full((120, 3), np.nan), base(S)[:, 3:]], axis=1)
    calls = []
    search = _core.local_search

    def counted(*args, **kwargs):
        search(*args, **kwargs)
        calls.append((args[10].copy(), args[11].copy()))  # s*, the answer's windows

    monkeypatch.setattr(_core, "local_search", counted)
    r = local.complete(X, retries=0)
    assert len(calls) == 1
    s, windows = calls[0]
    np.testing.assert_array_equal(windows, local._windows_from_s(s))
    np.testing.assert_array_equal(r.s, s)
    np.testing.assert_allclose(r.w, local(r.s), rtol=0, atol=1e-12)


def test_the_evaluation_has_the_same_bits_on_one_cpu_and_agrees_across_kernels(tmp_path,
                                                                               cpp_build):
    """The kernels are chosen once per process (AVX2 with fused multiply-adds where the CPU
    has them, else portable loops): built at two optimisation levels, the programs give the
    same bits; within each, a values-only evaluation, one with the Jacobian and one with the
    Hessian agree bit for bit on what they share (the program checks). The portable kernels
    round each product before adding it, the fused ones do not: the two agree to rounding,
    not bit for bit (as two CPUs do)."""
    import subprocess

    # tests/cpp/evaluation_bits.cpp built -O2, -O1 and -O1 -DPSOM_NO_AVX2, each with
    # -ffp-contract=off (tests/cpp/CMakeLists.txt)
    printed, numbers = [], []
    for name in ("evaluation_bits_O2", "evaluation_bits_O1", "evaluation_bits_O1_portable"):
        exe, data = cpp_build.program(name), tmp_path / (name + ".bin")
        printed.append(subprocess.run([str(exe), str(data)], check=True, capture_output=True,
                                      text=True).stdout.split())
        numbers.append(np.fromfile(data).reshape(-1, 2))
    (chosen, bits), (chosen_o1, bits_o1), (portable, _) = printed
    assert portable == "portable" and chosen == chosen_o1
    assert bits == bits_o1  # one CPU, one kernel: the same bits at any optimisation level
    np.testing.assert_array_equal(numbers[0], numbers[1])
    fast, plain = numbers[0], numbers[2]
    np.testing.assert_array_equal(fast[:, 1] == 0, plain[:, 1] == 0)
    # to rounding (here at most 1.5e-15 of the largest value of its kind): each entry sums
    # at most a few hundred products; a wrong term or index would differ on the scale of
    # the values themselves
    error = np.abs(fast[:, 0] - plain[:, 0])
    assert np.all(error <= 1e-13 * fast[:, 1]), error.max()
    if chosen == "portable":  # no AVX2 / FMA here: the same code
        np.testing.assert_array_equal(fast, plain)
    else:
        assert np.any(error > 0)  # the fused kernels did run


def test_a_mapping_call_gives_the_full_outputs_values_and_reports_the_unmatched():
    """The values-only call (one compiled call into the output columns) answers as the
    full-output call does, bit for bit on one machine, and falls back to it to report."""
    from psom import ConvergenceWarning
    from psom.errors import NonFiniteError

    model = random_model((4, 5, 3), 6, seed=8)
    rng = np.random.default_rng(9)
    S = np.stack([rng.uniform(a[0], a[-1], 64) for a in model.nodes], axis=1)
    inputs = np.ascontiguousarray(model(S)[:, [5, 3, 4]])  # not in component order
    inverse = model.mapping([5, 3, 4], [2, 0, 1])
    values, result = inverse(inputs, full_output=True)
    matched = result.status == Status.MATCHED
    assert matched.sum() >= 40 and not matched.all()
    with pytest.warns(ConvergenceWarning, match="did not match"):
        np.testing.assert_array_equal(inverse(inputs), values)
    np.testing.assert_array_equal(inverse(inputs[matched]), values[matched])
    one = int(np.flatnonzero(matched)[0])
    np.testing.assert_array_equal(inverse(inputs[one]), values[one])
    bad = inputs.copy()
    bad[3, 1] = np.nan
    with pytest.raises(NonFiniteError, match="mapping inputs"):
        inverse(bad)


@pytest.fixture(scope="module")
def local_probe(cpp_build) -> list[str]:
    """tests/cpp/completion_probe.cpp in its Local-PSOM mode (tests/cpp/CMakeLists.txt)."""
    return [str(cpp_build.program("completion_probe")), "local"]


@pytest.mark.parametrize("selection", ["centred", "lower"])
def test_a_local_psom_saved_by_python_completes_in_cpp_as_in_python(tmp_path, selection,
                                                                    local_probe):
    """psom::Model::local_completion on a LocalPSOM file: LocalPSOM.complete's statuses and
    iterations, its values to rounding (the C++ builds the window bases from the nodes)."""
    import subprocess

    base = random_model((6, 5, 4), 6, seed=15)
    local = psom.LocalPSOM(base.weights, base.nodes, subgrid=3, selection=selection)
    psom.save(local, tmp_path / "local.npz")
    rng = np.random.default_rng(16)
    S = np.stack([rng.uniform(a[0], a[-1], 60) for a in local.nodes], axis=1)
    X = np.concatenate([np.full((60, 3), np.nan), base(S)[:, 3:]], axis=1)
    want = local.complete(X, retries=0)  # one start, as in C++
    text = "\n".join(" ".join(repr(float(v)) for v in row) for row in X[:, 3:])
    done = subprocess.run([*local_probe, str(tmp_path / "local.npz"), "3", "3", "4", "5"],
                          input=text, capture_output=True, text=True, check=True)
    rows = np.array([[float(v) for v in line.split()] for line in done.stdout.splitlines()])
    d, m = local.d, local.m
    stats = rows[:, 2 * d + m:]
    np.testing.assert_array_equal(stats[:, 5], want.status)
    np.testing.assert_array_equal(stats[:, 1], want.iterations)
    np.testing.assert_allclose(rows[:, d:d + m], want.s, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(rows[:, :d], want.x, rtol=1e-8, atol=1e-10)
    assert (want.status == Status.MATCHED).sum() >= 20
