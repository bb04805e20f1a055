"""Keyword options: unknown names refused with the closest valid one, and the deprecated
name of the metric.

Every public function that takes ``**options`` checks their names here before any
work, so a typo (``max_iters=3``) fails with a `psom.errors.OptionError` that names the
option meant instead of a bare ``TypeError`` from deep inside, or no error at all.
"""

from __future__ import annotations

import difflib
import inspect
import warnings
from collections.abc import Callable, Collection, Iterable
from typing import Any

from .errors import MetricError, OptionError

__all__ = ["check_keywords", "renamed_metric"]


def _parameters(caller: Callable[..., Any] | None) -> list[str]:
    """The options among ``caller``'s parameters: those with a default or keyword-only
    (not the data it is called with, not ``*args`` / ``**options``)."""
    if caller is None:
        return []
    try:
        params = inspect.signature(caller).parameters.values()
    except (TypeError, ValueError):  # pragma: no cover - builtins without a signature
        return []
    return [p.name for p in params
            if p.kind == p.KEYWORD_ONLY or (p.default is not p.empty
                                            and p.kind != p.VAR_KEYWORD)]


def check_keywords(given: Iterable[str], valid: Collection[str],
                   caller: Callable[..., Any] | None = None,
                   deprecated: Collection[str] = ("weights",)) -> None:
    """Raise `OptionError` for the first name of ``given`` that is not in ``valid``.

    The message names the function (``caller``), the unknown option, the closest valid
    name (difflib, among ``valid`` and the caller's own parameters, leaving out the
    ``deprecated`` ones) and every valid option. Only the refusal inspects ``caller``,
    so a call with known options costs one membership test per option.
    """
    unknown = [name for name in given if name not in valid]
    if not unknown:
        return
    name = unknown[0]
    own = [p for p in _parameters(caller) if p not in deprecated]
    candidates = sorted(set(valid) | set(own))
    close = difflib.get_close_matches(str(name), candidates, n=1, cutoff=0.6)
    where = f"{getattr(caller, '__qualname__', 'options')}()" if caller is not None else "options"
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    raise OptionError(f"{where}: unknown option {name!r}{hint}; valid options: "
                      f"{', '.join(candidates)}")


def renamed_metric(metric: Any, weights: Any, stacklevel: int = 3) -> Any:
    """The metric given as ``metric=`` or by its deprecated name ``weights=`` (warns).

    ``weights`` names the reference vectors everywhere else in psom; as the name of the
    metric it is kept working for a while, with a `DeprecationWarning` pointing at the
    caller's line (``stacklevel`` 3: the public function calling this one, and its caller).
    """
    if weights is None:
        return metric
    if metric is not None:
        raise MetricError("give the metric as metric= only (weights= is its old name)")
    warnings.warn("weights= is deprecated as the name of the metric; use metric=",
                  DeprecationWarning, stacklevel=stacklevel)
    return weights
