"""The top-level namespace is the public API: ``__all__``, the dunders and the public
submodules; the version is written once (pyproject.toml) and read from the metadata."""

import importlib
import importlib.metadata
import json
import subprocess
import sys
import tomllib
import types
from pathlib import Path

import pytest

import psom

ROOT = Path(__file__).resolve().parents[1]

#: The submodules that are public API beyond ``__all__`` (the rest are internal).
PUBLIC_SUBMODULES = {"baselines", "dask", "errors", "kinematics", "modulation", "multistart",
                     "nodes", "persistence", "plot", "reproduce", "robotics", "sklearn", "tasks"}


def _fresh_namespace() -> list[str]:
    """``dir(psom)`` right after ``import psom`` in a new interpreter (this process has
    imported more submodules by now), from the same source tree as this test's psom."""
    src = str(Path(psom.__file__).resolve().parents[1])
    code = f"import sys, json; sys.path.insert(0, {src!r}); import psom; " \
           "print(json.dumps(dir(psom)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout)


def _dunder(name: str) -> bool:
    return name.startswith("__") and name.endswith("__")


def test_version_is_the_installed_metadata_and_pyproject_s():
    declared = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert psom.__version__ == importlib.metadata.version("psom") == declared


def test_all_lists_every_public_name_and_each_resolves():
    names = _fresh_namespace()
    public = {n for n in names if not n.startswith("_")
              and not isinstance(getattr(psom, n), types.ModuleType)}
    assert public <= set(psom.__all__), sorted(public - set(psom.__all__))
    assert len(psom.__all__) == len(set(psom.__all__))
    for name in psom.__all__:
        assert getattr(psom, name) is not None


def test_every_error_and_warning_type_is_at_the_top_level():
    assert set(psom.errors.__all__) <= set(psom.__all__)


@pytest.mark.parametrize("name", sorted(PUBLIC_SUBMODULES))
def test_public_submodules_import_by_name_and_as_attributes(name):
    optional = {"plot": "matplotlib", "sklearn": "sklearn", "dask": "dask",
                "robotics": "roboticstoolbox"}
    if name in optional:
        pytest.importorskip(optional[name])
    module = importlib.import_module(f"psom.{name}")
    assert getattr(psom, name) is module
    assert module.__doc__, f"psom.{name} has no module docstring"


def test_unknown_attributes_raise_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'nonexistent'"):
        psom.nonexistent  # noqa: B018


def test_dir_is_all_plus_dunders_plus_public_submodules():
    names = set(_fresh_namespace())
    extra = {n for n in names - set(psom.__all__) if not _dunder(n)}
    assert extra == PUBLIC_SUBMODULES - set(psom.__all__), sorted(extra ^ PUBLIC_SUBMODULES)
    # and so it stays in this process, after psom's internals and an old name were imported
    importlib.import_module("psom._search")
    with pytest.warns(DeprecationWarning):
        importlib.import_module("psom.rules")
    assert set(dir(psom)) == set(psom.__all__) | PUBLIC_SUBMODULES | {
        n for n in vars(psom) if _dunder(n)}


#: The internal modules that had public names before they were made private.
RENAMED = ["basis", "cli", "compiled", "evaluation", "fitting", "kernel", "learning", "llm",
           "local", "manifold", "mapping", "meta", "rules", "search", "tbox", "topology",
           "utils"]


def test_internal_modules_are_private_and_every_other_module_is_public():
    src = Path(psom.__file__).resolve().parent
    modules = {p.stem for p in src.glob("*.py") if p.stem != "__init__"} \
        | {p.name for p in src.iterdir() if (p / "__init__.py").exists()}
    public = {m for m in modules if not m.startswith("_")}
    assert public == PUBLIC_SUBMODULES
    assert {f"_{m}" for m in RENAMED} <= modules


def _old_name_check(name: str) -> str:
    # `import psom.<name>` and `psom.<name>` each warn, and bind the private module itself
    # (one module object)
    return ("import sys, warnings\n"
            "with warnings.catch_warnings(record=True) as seen:\n"
            "    warnings.simplefilter('always')\n"
            f"    import psom.{name} as old\n"
            f"    assert old is sys.modules['psom._{name}'] is psom._{name}, old\n"
            f"    assert old.__spec__.name == 'psom._{name}', old.__spec__\n"
            f"    assert psom.{name} is old\n"
            "assert [w.category for w in seen] == [DeprecationWarning], seen\n"
            f"assert 'psom._{name}' in str(seen[0].message) and seen[0].filename == '<string>'\n"
            "del sys.modules[old.__name__.replace('_', '', 1)], psom.__dict__[" f"{name!r}]\n"
            "with warnings.catch_warnings(record=True) as seen:\n"
            "    warnings.simplefilter('always')\n"
            f"    assert psom.{name} is old\n"
            "assert [w.category for w in seen] == [DeprecationWarning], seen\n")


@pytest.fixture(scope="module")
def old_names() -> dict[str, str]:
    """Every old name's check, each in turn in one fresh program (so that no old name is
    imported before its own check: psom's code uses none of them): name -> "" when it
    passed, else its traceback. One interpreter for all of them instead of one each."""
    src = str(Path(psom.__file__).resolve().parents[1])
    code = (f"import json, sys, traceback; sys.path.insert(0, {src!r}); import psom\n"
            "results = {}\n"
            "for name, check in json.loads(sys.stdin.read()).items():\n"
            "    try:\n"
            "        exec(compile(check, '<string>', 'exec'), {'psom': psom})\n"
            "        results[name] = ''\n"
            "    except BaseException:\n"
            "        results[name] = traceback.format_exc()\n"
            "print(json.dumps(results))\n")
    checks = {name: _old_name_check(name) for name in RENAMED}
    done = subprocess.run([sys.executable, "-c", code], input=json.dumps(checks),
                          check=True, capture_output=True, text=True)
    return json.loads(done.stdout.splitlines()[-1])


@pytest.mark.parametrize("name", RENAMED)
def test_the_old_module_names_still_import_with_a_deprecation_warning(name, old_names):
    assert old_names[name] == "", old_names[name]


def test_a_model_pickled_under_the_old_module_name_still_loads(monkeypatch):
    import pickle

    # as in a fresh process (another test may have imported the old name already)
    monkeypatch.delitem(sys.modules, "psom.manifold", raising=False)
    monkeypatch.delitem(vars(psom), "manifold", raising=False)  # (hasattr would import it)
    model = psom.PSOM.from_function(lambda q: q ** 2, [(0.0, 1.0)], [3], names=["q", "y"])
    # protocol 2 names classes as text ("c<module>\n<name>\n"): the module path of main
    old = pickle.dumps(model, protocol=2).replace(b"psom._manifold\n", b"psom.manifold\n")
    assert b"psom.manifold\n" in old
    with pytest.warns(DeprecationWarning, match="psom._manifold"):
        back = pickle.loads(old)
    assert type(back) is psom.PSOM
    assert back.complete({"y": 0.25}).x[0] == pytest.approx(0.5, abs=1e-6)
