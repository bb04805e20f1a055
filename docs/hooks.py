"""mkdocs hooks: fill the gallery from the regenerated figures, keep the build green without them.

The figures and the report ``docs/reproduction.md`` are written by
``psom reproduce --all --report docs`` (committed as last generated); the gallery lists
whichever PNGs exist at build time, and a placeholder page stands in for the report in a
checkout that lacks it.
"""

from __future__ import annotations

import re
from pathlib import Path

from mkdocs.structure.files import File

MARKER = "<!-- gallery -->"
PLACEHOLDER = """# Reproduction report

This checkout has no generated report yet. `docs/reproduction.md` is written by the
reproduction suite (`psom reproduce --all --report ...`, see the README): every table of
the book beside the numbers measured when it runs, and every regenerated figure.
"""


def on_files(files, config):
    if files.get_file_from_path("reproduction.md") is None:
        files.append(File.generated(config, "reproduction.md", content=PLACEHOLDER))
    return files


def on_page_markdown(markdown: str, page, config, files):
    if MARKER not in markdown:
        return markdown
    # In the book's order: fig-8.3 before fig-8.11.
    figures = sorted(Path(config["docs_dir"], "figures").glob("*.png"),
                     key=lambda p: [int(n) for n in re.findall(r"\d+", p.stem)])
    if not figures:
        body = ("!!! note \"No figures in this build\"\n"
                "    Regenerate them with `psom reproduce --all --plots docs/figures` "
                "and rebuild the docs.\n")
    else:
        from psom.reproduce import registry

        titles = {exp.figure: f"{exp.figure}: {exp.title} (Sect. {exp.section})"
                  for exp in registry().values() if exp.figure}
        body = "\n".join(f"### {titles.get(p.stem, p.stem)}\n\n![{p.stem}](figures/{p.name})\n"
                         for p in figures)
    return markdown.replace(MARKER, body)
