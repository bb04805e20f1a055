"""Reproductions of the book's experiments: a registry of runnable tables and figures.

Each experiment is a function ``run(ctx) -> Result`` registered with
`experiment` in a module of this package; `load_all` imports every
module here, so adding a file is enough to add experiments. Every number is
computed when the experiment runs (fixed seeds), nothing is stored.
"""

from __future__ import annotations

import importlib
import json
import math
import textwrap
import pkgutil
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, SupportsFloat

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["Row", "Result", "Context", "Experiment", "experiment", "registry", "load_all",
           "format_result", "format_value", "summary_line", "rows_json"]


@dataclass
class Row:
    """One reported number: the book's value (None where the book gives none) beside ours."""

    label: str
    quantity: str
    book: float | None
    measured: float
    unit: str = ""


@dataclass
class Result:
    """What an experiment reports: rows, notes and the figure files it wrote."""

    rows: list[Row] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    figures: list[Path] = field(default_factory=list)

    def add(self, label: str, quantity: str, book: SupportsFloat | None,
            measured: SupportsFloat, unit: str = "") -> None:
        self.rows.append(Row(label, quantity, None if book is None else float(book),
                             float(measured), unit))

    def agreement(self, factor: float = 1.2) -> tuple[int, int]:
        """Rows with a book value that agree with it within ``factor`` (either way), and
        the rows with a book value that differ by more."""
        ratios = [r.measured / r.book for r in self.rows if r.book is not None]
        agree = sum(1.0 / factor <= q <= factor for q in ratios if q > 0)
        return agree, len(ratios) - agree


@dataclass
class Context:
    """How an experiment is run.

    Attributes
    ----------
    quick : bool
        A small configuration for smoke tests (fewer test points, smaller grids).
    plots_dir : Path or None
        Where to write the regenerated figures (PNG), None for no plots.
    seed : int
        Base seed; experiments derive their generators from it.
    """

    quick: bool = False
    plots_dir: Path | None = None
    seed: int = 0

    def savefig(self, fig: Figure, name: str, result: Result) -> None:
        """Write a matplotlib figure as ``plots_dir / (name + '.png')`` and record it."""
        if self.plots_dir is None:
            return
        path = Path(self.plots_dir) / f"{name}.png"
        fig.savefig(path, dpi=110, bbox_inches="tight")
        result.figures.append(path)
        import matplotlib.pyplot as plt

        plt.close(fig)


@dataclass
class Experiment:
    name: str
    section: str
    title: str
    run: Callable[[Context], Result]
    #: Name of the figure it writes (the experiment's own name unless declared otherwise).
    figure: str | None = None

    @property
    def has_plots(self) -> bool:
        return self.figure is not None


_REGISTRY: dict[str, Experiment] = {}


def experiment(name: str, *, section: str, title: str, plots: bool | str = False
               ) -> Callable[[Callable[[Context], Result]], Callable[[Context], Result]]:
    """Register ``run(ctx) -> Result`` as the experiment ``name`` (e.g. "table-8.3").

    ``plots`` is True for an experiment that draws the figure of its own name, or the name
    of the figure it draws (e.g. "fig-7.1" for "sect-7.1"), so the gallery can title it.
    """

    def register(run: Callable[[Context], Result]) -> Callable[[Context], Result]:
        if name in _REGISTRY:
            raise ValueError(f"experiment {name!r} registered twice")
        figure = (name if plots is True else plots) or None
        _REGISTRY[name] = Experiment(name, section, title, run, figure)
        return run

    return register


def load_all() -> dict[str, Experiment]:
    """Import every experiment module of this package and return the registry."""
    for info in pkgutil.iter_modules(__path__):
        if not info.name.startswith("_"):
            importlib.import_module(f"{__name__}.{info.name}")
    return _REGISTRY


def registry() -> dict[str, Experiment]:
    """All experiments, sorted by name."""
    return dict(sorted(load_all().items()))


def format_value(value: float | None) -> str:
    """A table cell for a number: "-" for none, four significant digits otherwise."""
    if value is None:
        return "-"
    if value == 0 or math.isnan(value):
        return f"{value:g}"
    return f"{value:.4g}" if 1e-3 <= abs(value) < 1e5 else f"{value:.3e}"


def summary_line(exp: Experiment, result: Result, seconds: float) -> str:
    """One line: name, rows, how many agree with the book within 1.2x, how many differ, time."""
    agree, differ = result.agreement()
    book = (f"{agree} within 1.2x of the book, {differ} differ" if agree + differ
            else "no book value")
    return f"{exp.name} (Sect. {exp.section}): {len(result.rows)} rows, {book}, {seconds:.1f} s"


def format_result(exp: Experiment, result: Result, *, seconds: float | None = None,
                  notes: bool = True, width: int | None = None) -> str:
    """Plain text: the title (after the `summary_line` when ``seconds`` is given), the table
    (label, quantity, book, measured, unit), then the notes, wrapped to ``width`` columns when
    given, or only counted when ``notes`` is False."""
    header = ("label", "quantity", "book", "measured", "unit")
    body = [(r.label, r.quantity, format_value(r.book), format_value(r.measured), r.unit)
            for r in result.rows]
    widths = [max(len(str(c)) for c in col) for col in zip(header, *body)]
    line = "  ".join(f"{{:<{w}}}" for w in widths)
    if seconds is None:
        out = [f"{exp.name}: {exp.title} (Sect. {exp.section})"]
    else:
        out = [summary_line(exp, result, seconds), exp.title]
    out += [line.format(*header), line.format(*("-" * w for w in widths))]
    out += [line.format(*row) for row in body]
    if not notes:
        if result.notes:
            out.append(f"({len(result.notes)} note{'s' * (len(result.notes) > 1)}: -v shows them)")
    elif width is None:
        out += [f"note: {n}" for n in result.notes]
    else:
        out += [textwrap.fill(n, width, initial_indent="note: ", subsequent_indent="      ")
                for n in result.notes]
    return "\n".join(out)


def rows_json(result: Result) -> str:
    """``{"rows": [{"label", "quantity", "book", "measured", "unit"}]}``."""
    return json.dumps({"rows": [asdict(r) for r in result.rows]}, indent=1)
