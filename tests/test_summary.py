"""repr and HTML summaries: a few lines that name lattice, spacing, domain and components, and
a batch summary whose size does not grow with the batch."""

import numpy as np
import pytest

import psom
from psom import PSOM, FactorizedMetaPSOM, LocalPSOM, MetaPSOM, Status
from psom._summary import spacing
from planar_arm import arm


@pytest.fixture(scope="module")
def model():
    return PSOM.from_function(arm, [(0.0, 1.5), (0.3, 2.0)], (4, 5), spacing="chebyshev",
                              names=["q1", "q2", "x", "y"])


def test_psom_repr_names_lattice_spacing_domain_and_parameter_components(model):
    lines = repr(model).splitlines()
    assert lines[0] == "PSOM(shape=(4, 5), d=4, names=['q1', 'q2', 'x', 'y'])"
    assert len(lines) == 4
    assert "4 x 5 = 20 nodes, chebyshev spacing" in lines[1]
    assert lines[2].split()[1:] == ["q1", "[0,", "1.5],", "q2", "[0.3,", "2]"]
    assert "q1* q2* x y" in lines[3] and "(* holds a parameter)" in lines[3]
    html = model._repr_html_()
    assert html.count("<tr>") == 3 and "chebyshev spacing" in html and "&#x27;q1&#x27;" in html


def test_spacing_is_detected_per_axis_up_to_an_affine_map():
    assert spacing(psom.nodes.equidistant(5, 2.0, 7.0)) == "equidistant"
    assert spacing(psom.nodes.chebyshev(5, -3.0, 1.0)) == "chebyshev"
    assert spacing([0.0, 1.0, 3.0]) == "custom"
    # three Chebyshev nodes are evenly spaced: only the domain tells them apart
    assert spacing(psom.nodes.chebyshev(3, 0, 1), (0, 1)) == "chebyshev"
    assert spacing(psom.nodes.chebyshev(3, 0, 1)) == "equidistant"
    mixed = PSOM(np.zeros((3, 4, 2)), [psom.nodes.chebyshev(3, -2, 2), [0.0, 0.1, 0.5, 1.0]],
                 domain=[(-2, 2), (0, 1)])
    text = repr(mixed)
    assert "chebyshev, custom spacing" in text and "s1 [-2, 2], s2 [0, 1]" in text
    assert "x1 x2 (none holds a parameter)" in text


def test_local_and_meta_psom_summaries():
    local = LocalPSOM.from_function(np.sin, [(0.0, 3.0)], [7], subgrid=3)
    lines = repr(local).splitlines()
    assert lines[0] == "LocalPSOM(shape=(7,), d=2)"
    assert "7 nodes, equidistant spacing" in lines[1] and "s1 [0, 3]" in lines[2]
    assert lines[-1].split() == ["local", "sub-grid", "3,", "selection", "'centred'"]
    c = np.array([[0.0], [1.0], [2.0]])
    meta = MetaPSOM.invest(c, np.hstack([1 + c, c ** 2]))
    text = repr(meta)
    assert text.splitlines()[0] == "MetaPSOM(shape=(3,), n_context=1, n_omega=2)"
    assert "omega: the other 2" in text and "<table>" in meta._repr_html_()
    both = repr(FactorizedMetaPSOM([meta, meta])).splitlines()
    assert both[0] == "FactorizedMetaPSOM(2 parts, n_omega=4)" and len(both) == 3


def test_many_components_are_elided():
    text = repr(PSOM(np.zeros((2, 2, 40)), names=[f"c{k}" for k in range(40)]))
    assert text.splitlines()[0] == "PSOM(shape=(2, 2), d=40)"
    assert "40: c0 c1" in text and "c39" in text and "c20" not in text and len(text) < 400


def test_repr_of_ten_thousand_queries_is_short_and_counts_right(model):
    rng = np.random.default_rng(0)
    X = np.c_[np.full((10_000, 2), np.nan), rng.uniform(-1.0, 2.0, (10_000, 2))]
    result = model.complete(X)
    text = repr(result)
    assert len(text) < 800 and len(text.splitlines()) <= 10
    assert text == result.summary()
    counts = result.status_counts()
    matched = counts[Status.MATCHED]
    assert text.splitlines()[0] == (f"Completion of 10000 queries: {matched}/10000 matched "
                                    f"({100 * matched / 10000:.1f} %)")
    assert 0 < matched < 10_000
    for st, n in counts.items():
        assert f"{st.name.lower().replace('_', ' ')} {n}" in text
    assert f"max {int(result.iterations.max())}" in text
    assert f"median {np.median(result.residual):.4g}" in text
    html = result._repr_html_()
    assert html.count("<tr>") == 4 and len(html) < 2000


def test_single_and_empty_completions(model):
    one = model.complete([np.nan, np.nan, 1.2, 1.0])
    lines = repr(one).splitlines()
    assert lines[0].startswith(f"Completion of one query: {one.status.name.lower()}, residual")
    assert lines[1].split()[0] == "x" and lines[2].split()[0] == "s"
    empty = model.complete(np.empty((0, 4)))
    assert repr(empty) == "Completion of 0 queries: 0/0 matched"


def test_lazy_dask_completion_summary_computes_nothing(model):
    da = pytest.importorskip("dask.array")
    import psom.dask

    lazy = psom.dask.complete(model, da.from_array(np.full((50, 4), np.nan) + [0, 0, 1, 1],
                                                   chunks=10))
    text = repr(lazy)
    assert text.startswith("Completion of 50 queries (lazy dask arrays") and "chunks" in text
