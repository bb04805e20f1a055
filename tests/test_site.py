"""The documentation site builds strictly and renders its cross-references (mkdocs extra)."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("mkdocs")
pytest.importorskip("mkdocstrings")

ROOT = Path(__file__).resolve().parents[1]
# in the source a role precedes a backtick; on a built page the backticks became <code>
SPHINX_ROLE = re.compile(r":(?:py:)?(?:func|meth|class|mod|attr|data|obj|exc|const):(?:`|<code>)")


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    out = tmp_path_factory.mktemp("site")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "src"),
                                                          os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-d",
                           str(out)], cwd=ROOT, env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    return out


@pytest.mark.slow  # builds the site: about 10 s
def test_api_pages_show_no_sphinx_roles_and_link_their_references(site):
    pages = sorted((site / "api").glob("*/index.html"))
    assert len(pages) >= 9
    for page in pages:
        text = page.read_text()
        assert not SPHINX_ROLE.search(text), f"{page.parent.name}: a Sphinx role is shown as text"
        # a formula's s* or a* outside backticks pairs up into emphasis over half a sentence
        emphasised = [re.sub(r"<[^>]+>", "", e) for e in re.findall(r"<em>(.*?)</em>", text,
                                                                     flags=re.S)]
        assert all(len(e.split()) <= 2 for e in emphasised), (page.parent.name, emphasised)
    core = (site / "api" / "core" / "index.html").read_text()
    # a docstring reference became a link to its target's anchor
    assert re.search(r'<a class="autorefs[^"]*"[^>]* href="#psom\.PSOM\.complete"', core)


@pytest.mark.slow  # builds the site: about 10 s
def test_every_gallery_figure_has_a_title(site):
    from psom.reproduce import registry

    page = (site / "gallery" / "index.html").read_text()
    headings = re.findall(r"<h3[^>]*>(.*?)<a", page, flags=re.S)
    figures = sorted(p.stem for p in (ROOT / "docs" / "figures").glob("*.png"))
    assert len(headings) == len(figures)
    titled = {exp.figure for exp in registry().values() if exp.figure}
    assert set(figures) <= titled
    for heading in headings:
        name, _, title = heading.strip().partition(": ")
        assert name in figures and title, heading


@pytest.mark.slow  # builds the site: about 10 s
def test_home_page_lists_every_extra(site):
    import tomllib

    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"]
    home = (site / "index.html").read_text()
    for extra in set(extras) - {"all", "test"}:
        assert f"<code>{extra}</code>" in home, extra


def test_api_pages_with_a_member_list_list_every_public_function_and_class():
    # a page that names its members explicitly must not silently drop a new public one
    import importlib
    import inspect
    import re

    pages = Path(__file__).resolve().parents[1] / "docs" / "api"
    checked = 0
    for page in sorted(pages.glob("*.md")):
        text = page.read_text()
        for module, members in re.findall(r"^::: (psom[\w.]*)\n(?:\s+.*\n)*?\s+members: \[(.*?)\]",
                                          text, flags=re.M):
            listed = {m.strip() for m in members.split(",")}
            mod = importlib.import_module(module)
            public = {n for n in getattr(mod, "__all__", ())
                      if inspect.isfunction(getattr(mod, n)) or inspect.isclass(getattr(mod, n))}
            assert public <= listed, f"{page.name}: {module} does not show {public - listed}"
            checked += 1
    assert checked >= 4  # dask, persistence, plot, sklearn
