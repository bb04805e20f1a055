"""Command line: ``psom reproduce ...``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["main"]


def _reproduce(args: argparse.Namespace) -> int:
    from .reproduce import Context, format_result, registry, rows_json

    experiments = registry()
    if args.list:
        for exp in experiments.values():
            print(f"{exp.name:<22} Sect. {exp.section:<8} {exp.title}")
        return 0
    names = list(experiments) if args.all else args.names
    if not names:
        print("name an experiment, or use --all / --list", file=sys.stderr)
        return 2
    unknown = [n for n in names if n not in experiments]
    if unknown:
        print(f"unknown experiment(s) {', '.join(unknown)}; known: {', '.join(experiments)}",
              file=sys.stderr)
        return 2
    plots = None
    if args.plots is not None:
        plots = Path(args.plots)
        try:
            plots.mkdir(parents=True, exist_ok=True)
            probe = plots / ".psom-write-test"
            probe.write_text("")
            probe.unlink()
        except OSError as exc:
            print(f"cannot write plots to {plots}: {exc.strerror}", file=sys.stderr)
            return 2
        try:
            import matplotlib

            matplotlib.use("Agg")
        except ImportError:
            print("--plots needs matplotlib: pip install 'psom[plots]'", file=sys.stderr)
            return 2
    ctx = Context(quick=args.quick, plots_dir=plots, seed=args.seed)
    for name in names:
        exp = experiments[name]
        result = exp.run(ctx)
        print(rows_json(result) if args.json else format_result(exp, result) + "\n")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="psom", description="Parameterized Self-Organizing Maps")
    sub = parser.add_subparsers(dest="command", required=True)
    rep = sub.add_parser("reproduce", help="run the book's experiments")
    rep.add_argument("names", nargs="*", help="experiment names (see --list)")
    rep.add_argument("--list", action="store_true", help="list the experiments")
    rep.add_argument("--all", action="store_true", help="run every experiment")
    rep.add_argument("--json", action="store_true", help="print machine-readable rows")
    rep.add_argument("--quick", action="store_true", help="small configurations (smoke test)")
    rep.add_argument("--plots", metavar="DIR", help="write the regenerated figures as PNG")
    rep.add_argument("--seed", type=int, default=0, help="base random seed (default 0)")
    args = parser.parse_args(argv)
    if args.command == "reproduce":
        return _reproduce(args)
    return 2


if __name__ == "__main__":
    sys.exit(main())
