"""Every default the docs quote is the code's default.

The pages and the README quote defaults in these forms, each parsed here from the text:
"`name` (..., default 0.1)", "`tol` (1e-9 m and rad by default)", "`refine=True`
(the default)" and "**`workers=`** (...): ... the default `-1`". Each quoted value is
compared with the default of that parameter in the code: the `SearchOptions` fields and
the parameters of every public function and class.
Where a parameter has different defaults in different places, the sentence must say
which (a link such as [`SearchOptions`][psom.SearchOptions], or a page about one module).
"""

import ast
import dataclasses
import importlib
import inspect
import re
from pathlib import Path

import pytest

import psom

ROOT = Path(__file__).resolve().parents[1]
PAGES = sorted((ROOT / "docs").rglob("*.md")) + [ROOT / "README.md"]

VALUE = r"`?(?P<value>-?[0-9][0-9.e+-]*|True|False|None|\"[^\"]*\"|'[^']*')`?"
PATTERNS = [
    # `name` (..., default 0.1)  /  `SearchOptions.name` (default 0.05)
    re.compile(r"`(?:[\w.]+\.)?(?P<name>\w+)`(?P<context>(?:[^.;`]|`[^`]*`|\.(?=\w)){0,80}?)"
               r"\bdefault[: ]\s*" + VALUE),
    # **`name=`** (...): ... the default `-1` is ...  (within one paragraph, no other name=)
    re.compile(r"`(?P<name>\w+)=`(?P<context>(?:(?!`\w+=`)[^\n]){0,300}?)\bthe default " + VALUE),
    # `name` (1e-9 m and rad by default)
    re.compile(r"`(?P<name>\w+)`\s*\((?P<context>)" + VALUE + r"[^)]*\bby default\)"),
    # `name=True` (the default)  /  `name="auto"` (the default of [`PSOMRegressor`][...])
    re.compile(r"`(?P<name>\w+)=" + VALUE.strip("`?")
               + r"`\s*\((?P<context>)the default(?: of [^)]*)?\)"),
]
# pages about one module: their unqualified parameters are that module's
PAGE_MODULES = {"robotics.md": "psom.robotics", "parallelism.md": None}
MODULES = ["psom", "psom.robotics", "psom.sklearn", "psom.dask", "psom.plot", "psom.multistart",
           "psom.modulation", "psom.kinematics", "psom.baselines", "psom._meta", "psom._tbox",
           "psom._learning", "psom._fitting", "psom._local"]


def _callables():
    """(qualified name, callable) of every public function, class and public method."""
    seen = set()
    for name in MODULES:
        try:
            module = importlib.import_module(name)
        except ImportError:  # an optional extra that is not installed
            continue
        for attr in getattr(module, "__all__", dir(module)):
            obj = getattr(module, attr, None)
            if obj is None or id(obj) in seen or not callable(obj):
                continue
            seen.add(id(obj))
            owner = getattr(obj, "__module__", "") or ""
            yield f"{owner}.{getattr(obj, '__qualname__', attr)}", obj
            if inspect.isclass(obj):
                for meth_name, meth in vars(obj).items():
                    if not meth_name.startswith("_") and callable(meth):
                        yield f"{owner}.{obj.__qualname__}.{meth_name}", meth


def _defaults():
    """parameter name -> {where: default}."""
    table: dict[str, dict[str, object]] = {}
    for field in dataclasses.fields(psom.SearchOptions):
        table.setdefault(field.name, {})["psom.SearchOptions"] = field.default
    for where, obj in _callables():
        try:
            params = inspect.signature(obj).parameters.values()
        except (TypeError, ValueError):
            continue
        for p in params:
            if p.default is not p.empty:
                table.setdefault(p.name, {})[where] = p.default
    return table


def _mentions():
    for page in PAGES:
        for paragraph in re.split(r"\n\s*\n", page.read_text()):
            text = re.sub(r"\s+", " ", paragraph)  # sentences wrap across lines
            for pattern in PATTERNS:
                for m in pattern.finditer(text):
                    yield page.name, m.group("name"), m.group("value"), m.group(0)


DEFAULTS = _defaults()
MENTIONS = list(_mentions())


def test_the_parser_finds_the_quoted_defaults():
    found = {(page, name) for page, name, _, _ in MENTIONS}
    # the ones known to be quoted: if the parser stops seeing them the test proves nothing
    assert {("choosing.md", "margin"), ("choosing.md", "residual_tol"),
            ("README.md", "margin"), ("robotics.md", "tol"), ("robotics.md", "refine"),
            ("parallelism.md", "workers")} <= found, sorted(found)


@pytest.mark.parametrize("page,name,value,sentence", MENTIONS,
                         ids=[f"{p}:{n}" for p, n, _, _ in MENTIONS])
def test_quoted_default_is_the_code_s(page, name, value, sentence):
    sources = DEFAULTS.get(name)
    if not sources:
        if page in PAGE_MODULES and PAGE_MODULES[page]:
            pytest.importorskip(PAGE_MODULES[page])
        pytest.fail(f"{page}: the docs quote a default for {name!r}, which no public "
                    f"signature or SearchOptions field has: {sentence!r}")
    linked = re.findall(r"\]\[([\w.]+)\]", sentence) + re.findall(r"`(\w+)\.\w+`", sentence)
    narrowed = {w: d for w, d in sources.items() if any(t.split(".")[-1] in w.split(".")
                                                        for t in linked)}
    module = PAGE_MODULES.get(page)
    if not narrowed and module:
        narrowed = {w: d for w, d in sources.items() if w.startswith(module + ".")}
    candidates = narrowed or sources
    distinct = {repr(d) for d in candidates.values()}
    assert len(distinct) == 1, (f"{page}: {name!r} has different defaults {candidates}; the "
                                f"sentence must say whose it quotes: {sentence!r}")
    (code,) = {repr(d): d for d in candidates.values()}.values()
    quoted = ast.literal_eval(value)
    assert quoted == code, (f"{page} quotes {name}={value} but the code's default is {code!r} "
                            f"({sorted(candidates)}): {sentence!r}")
