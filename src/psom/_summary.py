"""Short text and HTML summaries of models and completions (their ``repr`` and
``_repr_html_``): a few labelled lines however large the lattice or the batch."""

from __future__ import annotations

import html
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from .nodes import chebyshev, equidistant

if TYPE_CHECKING:
    from ._manifold import PSOM
    from ._meta import FactorizedMetaPSOM, MetaPSOM
    from ._completion import Completion

#: A head line and (label, value) lines.
Summary = tuple[str, list[tuple[str, str]]]

#: Names listed before the list is elided ("a b c ... y z").
_MAX_NAMES = 10


def _g(value: Any) -> str:
    return f"{float(value):.4g}"


def _elide(items: list[str], limit: int = _MAX_NAMES) -> str:
    if len(items) <= limit:
        return " ".join(items)
    return " ".join(items[:limit - 2] + ["...", f"({len(items) - limit + 1} more)", items[-1]])


def spacing(axis: ArrayLike, domain: ArrayLike | None = None) -> str:
    """"equidistant", "chebyshev" or "custom": the node set an axis is.

    Chebyshev nodes of the axis' ``domain`` (lo, hi) come first: with three nodes they
    are also evenly spaced between the border nodes. Otherwise the node set is compared
    up to an affine map of its end nodes.

    Examples
    --------
    >>> spacing([0.0, 2.0, 4.0]), spacing(chebyshev(4, 0, 9)), spacing([0, 1, 3])
    ('equidistant', 'chebyshev', 'custom')
    >>> spacing(chebyshev(3, 0, 1), (0, 1)), spacing(chebyshev(3, 0, 1))
    ('chebyshev', 'equidistant')
    """
    a = np.asarray(axis, dtype=float)
    span = a[-1] - a[0]
    if domain is not None:
        lo, hi = np.asarray(domain, dtype=float)
        if np.allclose(a, chebyshev(a.size, lo, hi), rtol=0, atol=1e-9 * span):
            return "chebyshev"
    unit = (a - a[0]) / span
    for name, reference in (("equidistant", equidistant), ("chebyshev", chebyshev)):
        ref = reference(a.size)
        if np.allclose(unit, (ref - ref[0]) / (ref[-1] - ref[0]), rtol=0, atol=1e-9):
            return name
    return "custom"


def _axis_names(model: PSOM) -> list[str]:
    """s1, s2, ... or the name of the component that holds each axis' parameter value."""
    out = []
    for v, k in enumerate(model.parameter_components):
        out.append(model.names[k] if k is not None and model.names is not None else f"s{v + 1}")
    return out


def model_summary(model: PSOM) -> Summary:
    """Head line and (label, text) lines describing a PSOM or LocalPSOM."""
    names = ""
    if model.names is not None and len(model.names) <= _MAX_NAMES:
        names = f", names={list(model.names)}"
    return f"{type(model).__name__}(shape={model.shape}, d={model.d}{names})", _model_fields(model)


def _model_fields(model: PSOM) -> list[tuple[str, str]]:
    kinds = [spacing(a, lim) for a, lim in zip(model.nodes, model.domain)]
    kind = kinds[0] if len(set(kinds)) == 1 else ", ".join(kinds)
    shape = " x ".join(map(str, model.shape))
    count = f"{shape} = {int(np.prod(model.shape))}" if model.m > 1 else shape
    fields = [("lattice", f"{count} nodes, {kind} spacing")]
    fields.append(("domain", ", ".join(f"{n} [{_g(lo)}, {_g(hi)}]"
                                       for n, (lo, hi) in zip(_axis_names(model), model.domain))))
    params = {k for k in model.parameter_components if k is not None}
    labels = list(model.names) if model.names is not None else [f"x{k + 1}" for k in
                                                                  range(model.d)]
    marked = [f"{n}*" if k in params else n for k, n in enumerate(labels)]
    legend = " (* holds a parameter)" if params else " (none holds a parameter)"
    fields.append(("components", f"{model.d}: " + _elide(marked) + legend))
    config = model.config
    if "subgrid" in config:  # a LocalPSOM (read through the model protocol: no import)
        fields.append(("local", f"sub-grid {' x '.join(map(str, config['subgrid']))}, "
                                f"selection {config['selection']!r}"))
    chosen = model.metadata.get("fit") if isinstance(model.metadata, dict) else None
    if isinstance(chosen, dict) and "method" in chosen:  # psom.fit(method="auto")
        fields.append(("fit", f"{chosen['method']}: {chosen.get('reason', '')}"))
    return fields


def meta_summary(meta: MetaPSOM) -> Summary:
    """A MetaPSOM: its lattice of prototype contexts, context and omega sizes."""
    head = f"MetaPSOM(shape={meta.shape}, n_context={meta.n_context}, n_omega={meta.n_omega})"
    fields = [(label, value) for label, value in _model_fields(meta.psom)
              if label != "components"]
    context = [n for n in (meta.psom.names or ())][:meta.n_context]
    span = f"s 1-{meta.n_context}" if meta.n_context > 1 else " 1"
    fields.append(("context", f"component{span}" + (
        f" ({_elide(context)})" if context else "") + f"; omega: the other {meta.n_omega}"))
    return head, fields


def factorized_summary(meta: FactorizedMetaPSOM) -> Summary:
    """A FactorizedMetaPSOM: one line per part."""
    head = f"FactorizedMetaPSOM({len(meta.parts)} parts, n_omega={meta.n_omega})"
    fields = [(f"part {i + 1}", f"{' x '.join(map(str, p.shape))} prototypes, n_context "
                                f"{p.n_context}, n_omega {p.n_omega}")
              for i, p in enumerate(meta.parts)]
    return head, fields


def text(head: str, fields: list[tuple[str, str]]) -> str:
    """The head, then one indented ``label  value`` line per field."""
    width = max((len(label) for label, _ in fields), default=0)
    return "\n".join([head] + [f"  {label:<{width}}  {value}" for label, value in fields])


def html_table(head: str, fields: list[tuple[str, str]]) -> str:
    """The same as a small HTML table (for notebooks)."""
    rows = "".join(f"<tr><th style='text-align:left'>{html.escape(label)}</th>"
                   f"<td style='text-align:left'>{html.escape(value)}</td></tr>"
                   for label, value in fields)
    return f"<div><code>{html.escape(head)}</code><table>{rows}</table></div>"


# ---------------------------------------------------------------------- completions
def _lazy(result: Completion) -> bool:
    return hasattr(result.status, "__dask_graph__")


def _vector(values: ArrayLike) -> str:
    return np.array2string(np.asarray(values, dtype=float), precision=4, threshold=8,
                           edgeitems=3, separator=", ", max_line_width=10_000)


def completion_summary(result: Completion) -> Summary:
    """Head line and (label, text) lines of a Completion: counts, never the arrays."""
    if _lazy(result):
        lazy: Any = result.x  # a dask array (typed as the ndarray of a computed result)
        shape = tuple(lazy.shape)
        return (f"Completion of {shape[0]} queries (lazy dask arrays; compute the fields "
                "you need)", [("x", f"{shape}, chunks {lazy.chunksize}")])
    # the statuses through the result's own counts (no import of psom._search, which
    # imports this module for the reprs)
    counts = result.status_counts()
    if np.ndim(result.status) == 0:
        status = next(st for st, n in counts.items() if n)
        head = (f"Completion of one query: {status.name.lower().replace('_', ' ')}, "
                f"residual {_g(result.residual)}, {int(result.iterations)} iterations")
        return head, [("x", _vector(result.x)), ("s", _vector(result.s))]
    total = sum(counts.values())
    matched = counts[type(next(iter(counts))).MATCHED]
    share = f" ({100.0 * matched / total:.1f} %)" if total else ""
    head = f"Completion of {total} queries: {matched}/{total} matched{share}"
    if not total:
        return head, []
    fields = [("status", ", ".join(f"{st.name.lower().replace('_', ' ')} {n}"
                                   for st, n in counts.items()))]
    its = np.asarray(result.iterations)
    fields.append(("iterations", f"mean {its.mean():.2f}, max {int(its.max())}"))
    r = np.asarray(result.residual, dtype=float)
    finite = r[np.isfinite(r)]
    if finite.size:
        q = np.percentile(finite, [50, 90, 99])
        line = f"median {_g(q[0])}, 90 % {_g(q[1])}, 99 % {_g(q[2])}, max {_g(finite.max())}"
    else:
        line = "none finite"
    if finite.size < r.size:
        line += f" ({r.size - finite.size} not finite)"
    fields.append(("residual", line))
    fields.append(("shapes", f"x {tuple(result.x.shape)}, s {tuple(result.s.shape)}"))
    return head, fields
