"""Command line: ``psom reproduce ...``.

``psom reproduce --list`` names every experiment, ``psom reproduce NAME ...`` runs some
(a one-line summary per experiment, then its table; ``-v`` adds the notes, wrapped to the
terminal), ``psom reproduce --all`` runs them all with a progress bar and a summary table;
``--report DIR`` writes the Markdown/HTML report with the figures (``docs/reproduction.md``
is ``psom reproduce --all --report docs``).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING

from . import __version__

if TYPE_CHECKING:
    from .reproduce import Experiment
    from .reproduce.report import Run

__all__ = ["main"]

# Optional extras an experiment may import, and what to install for them.
_EXTRAS = {"matplotlib": "plots", "sklearn": "sklearn", "dask": "dask", "distributed": "dask",
           "roboticstoolbox": "robotics"}


def _err(message: str) -> None:
    print(f"psom: {message}", file=sys.stderr)


def _writable_dir(path: Path, what: str) -> bool:
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".psom-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        _err(f"cannot write {what} to {path}: {exc.strerror or exc}")
        return False
    return True


def _missing_extra(exc: ImportError) -> str:
    """A one-line hint naming the extra to install for a failed optional import."""
    module = (getattr(exc, "name", None) or "").split(".")[0]
    extra = _EXTRAS.get(module)
    if extra is None:
        return str(exc)
    return f"needs {module}: pip install 'psom[{extra}]'"


def _summary_table(runs: list[Run]) -> str:
    from .reproduce.report import SUMMARY_HEADER, summary_rows

    body = summary_rows(runs)
    widths = [max(len(str(c)) for c in col) for col in zip(SUMMARY_HEADER, *body)]
    line = "  ".join(f"{{:<{w}}}" for w in widths)
    out = [line.format(*SUMMARY_HEADER), line.format(*("-" * w for w in widths))]
    out += [line.format(*row) for row in body]
    out.append(f"total {sum(r.seconds for r in runs):.1f} s, "
               f"{sum(r.result is None for r in runs)} failed")
    return "\n".join(out)


def _book_order(exp: Experiment) -> tuple[tuple[int, ...], str]:
    """Sort key: the book's section numbers, then the name (tables before figures within one)."""
    parts = tuple(int(p) if p.isdigit() else 0 for p in exp.section.split("."))
    return parts, exp.name


def _reproduce(args: argparse.Namespace, argv: list[str]) -> int:
    from ._progress import progress_bar
    from .reproduce import Context, format_result, registry, rows_json
    from .reproduce.report import Run, write_report

    experiments = {e.name: e for e in sorted(registry().values(), key=_book_order)}
    if args.list:
        for exp in experiments.values():
            print(f"{exp.name:<22} Sect. {exp.section:<8} {exp.title}")
        return 0
    names = list(experiments) if args.all else args.names
    if not names:
        _err("name an experiment, or use --all / --list")
        return 2
    unknown = [n for n in names if n not in experiments]
    if unknown:
        _err(f"unknown experiment(s) {', '.join(unknown)}; known: {', '.join(experiments)}")
        return 2
    plots = Path(args.plots) if args.plots is not None else None
    report = Path(args.report) if args.report is not None else None
    if report is not None:
        if not _writable_dir(report, "the report"):
            return 2
        plots = plots or report / "figures"
    if plots is not None:
        if not _writable_dir(plots, "plots"):
            return 2
        try:
            import matplotlib
        except ImportError:
            _err("--plots/--report need matplotlib: pip install 'psom[plots]'")
            return 2
        matplotlib.use("Agg")
    ctx = Context(quick=args.quick, plots_dir=plots, seed=args.seed)
    many = len(names) > 1
    # One bar over the experiments (tqdm when installed, else a line per experiment).
    bar = progress_bar(len(names), enabled=many and not args.no_progress, unit="exp",
                       fallback="lines", leave=True)
    width = min(shutil.get_terminal_size().columns, 120) - 1
    runs = []
    for name in names:
        bar.set_description(name)
        exp = experiments[name]
        start = time.perf_counter()
        try:
            result, error = exp.run(ctx), ""
        except ImportError as exc:
            result, error = None, _missing_extra(exc)
        except Exception as exc:
            if not many:
                raise
            result, error = None, f"{type(exc).__name__}: {exc}"
        runs.append(Run(exp, result, time.perf_counter() - start, error))
        bar.update()
        if result is None:
            _err(f"{name}: {error}")
        elif not args.json:
            bar.write(format_result(exp, result, seconds=runs[-1].seconds, notes=args.verbose,
                                    width=width) + "\n")
        elif not many:
            print(rows_json(result))
    bar.close()
    if args.json and many:
        print(json.dumps({"experiments": [
            {"name": r.experiment.name, "section": r.experiment.section,
             "title": r.experiment.title, "seconds": round(r.seconds, 3), "error": r.error or None,
             "rows": [asdict(row) for row in r.result.rows] if r.result else [],
             "notes": r.result.notes if r.result else [],
             "figures": [str(f) for f in r.result.figures] if r.result else []}
            for r in runs]}, indent=1))
    if many and not args.json:
        print(_summary_table(runs))
    if report is not None:
        md, page = write_report(runs, report, quick=args.quick,
                                command="psom reproduce " + " ".join(argv))
        print(f"report written to {md} and {page}", file=sys.stderr)
    return 1 if any(r.result is None for r in runs) else 0


def _seed(text: str) -> int:
    """``--seed``: an integer >= 0 (numpy's generators take no negative seed)."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text!r}")
    return value


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(prog="psom", description="Parameterized Self-Organizing Maps")
    parser.add_argument("--version", action="version", version=f"psom {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    rep = sub.add_parser("reproduce", help="run the book's experiments")
    rep.add_argument("names", nargs="*", help="experiment names (see --list)")
    rep.add_argument("--list", action="store_true", help="list the experiments")
    rep.add_argument("--all", action="store_true", help="run every experiment")
    rep.add_argument("--json", action="store_true",
                     help="print machine-readable rows (one document for several experiments)")
    rep.add_argument("--quick", action="store_true", help="small configurations (smoke test)")
    rep.add_argument("--plots", metavar="DIR", help="write the regenerated figures as PNG")
    rep.add_argument("--report", metavar="DIR",
                     help="write reproduction.md and reproduction.html (figures in DIR/figures)")
    rep.add_argument("-v", "--verbose", action="store_true",
                     help="print each experiment's notes (wrapped to the terminal width)")
    rep.add_argument("--no-progress", action="store_true",
                     help="no progress bar over several experiments (tqdm when installed)")
    rep.add_argument("--seed", type=_seed, default=0,
                     help="base random seed, an integer >= 0 (default 0)")
    args = parser.parse_args(argv)
    if args.command == "reproduce":
        return _reproduce(args, argv[1:])
    return 2


if __name__ == "__main__":
    sys.exit(main())
