"""Every Examples section in the package's docstrings runs and prints what it shows."""

import doctest
import importlib
import pkgutil

import numpy as np
import pytest

import psom

# the examples use no deprecated API (see test_deprecations.py)
pytestmark = pytest.mark.filterwarnings("error::DeprecationWarning")

OPTIONAL = {"psom.dask": "dask", "psom.sklearn": "sklearn", "psom.robotics": "roboticstoolbox"}


def _modules():
    for info in pkgutil.walk_packages(psom.__path__, "psom."):
        yield info.name


@pytest.mark.parametrize("name", sorted(_modules()))
def test_docstring_examples(name):
    if name in OPTIONAL:
        pytest.importorskip(OPTIONAL[name])
    module = importlib.import_module(name)
    with np.printoptions(legacy="1.25"):
        result = doctest.testmod(module, extraglobs={"np": np}, optionflags=doctest.ELLIPSIS
                                 | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0, f"{result.failed} docstring example(s) failed in {name}"
