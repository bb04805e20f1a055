"""One progress bar for every long call: tqdm when installed (the ``[progress]`` extra).

Library calls take ``progress=False`` by default and stay silent without tqdm; the
command line asks for ``fallback="lines"`` so a run without tqdm still says where it is.
"""

from __future__ import annotations

import sys
from typing import Any


class _Silent:
    """Stands in for a tqdm bar when progress is off (or tqdm is missing)."""

    def update(self, n: int = 1) -> None:
        pass

    def set_description(self, text: str) -> None:
        pass

    def close(self) -> None:
        pass

    def write(self, text: str) -> None:
        print(text, flush=True)

    def __enter__(self) -> _Silent:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class _Lines(_Silent):
    """A plain ``[i/n] name`` line on stderr per step, for terminals without tqdm."""

    def __init__(self, total: int) -> None:
        self.total, self.done = total, 0

    def set_description(self, text: str) -> None:
        print(f"[{self.done + 1}/{self.total}] {text}", file=sys.stderr, flush=True)

    def update(self, n: int = 1) -> None:
        self.done += n


def progress_bar(total: int, *, enabled: bool, desc: str | None = None, unit: str = "it",
                 fallback: str = "silent", leave: bool = False) -> Any:
    """A bar over ``total`` steps with ``update(n)``, ``set_description``, ``close`` and
    ``write`` (print a line to stdout without breaking the bar).

    ``enabled=False`` gives a silent stand-in; without tqdm ``fallback`` decides between
    silence ("silent") and one stderr line per described step ("lines"); ``leave`` keeps
    the finished bar on screen.
    """
    if not enabled:
        return _Silent()
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return _Lines(total) if fallback == "lines" else _Silent()
    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, dynamic_ncols=True,
                leave=leave)
