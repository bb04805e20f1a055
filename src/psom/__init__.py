"""psom: Parameterized Self-Organizing Maps for rapid learning of smooth mappings.

The core is [`PSOM`][psom.PSOM]: a smooth m-dimensional manifold through a lattice of
reference vectors, used as a continuous associative memory that completes any
subset of known components (Walter & Ritter; J. Walter, *Rapid Learning in Robotics*).
"""

import importlib as _importlib
import importlib.abc as _importlib_abc
import sys as _sys
import typing as _std_typing
from importlib.machinery import ModuleSpec as _ModuleSpec

from . import nodes
from ._basis import LagrangeBasis, lagrange_basis
from ._validation import memory_limit, set_memory_limit
from .errors import (CompletionError, ConvergenceWarning, DTypeError, ExtrapolationWarning,
                     MetricError, ModelFileError, ModelTypeError, NameMismatchError,
                     NodeSetError, NonFiniteError, OptionError, PSOMError, ResourceError,
                     ShapeError)
from ._manifold import PSOM
from ._local import LocalPSOM
from ._mapping import Mapping
from ._fitting import fit
from ._learning import Adaptation, SelfOrganized, adapt, self_organize
from ._llm import LocalLinearMap
from ._topology import (fold_fraction, quantization_error, topographic_error,
                        topographic_product)
from .persistence import load, save
from ._kernel import KernelPSOM, suggest
from ._meta import FactorizedMetaPSOM, MetaPSOM
from ._tbox import FunctionTBox, PSOMTBox, TBox
from ._search import Completion, SearchOptions, Status
from ._cmake import get_cmake_dir, get_include


def __version_from_metadata() -> str:
    # one version, written once in pyproject.toml, read from the installed metadata
    from importlib import metadata

    try:
        return metadata.version("psom")
    except metadata.PackageNotFoundError:  # pragma: no cover - a source tree never installed
        return "0+unknown"


__version__ = __version_from_metadata()
del __version_from_metadata

__all__ = [
    "PSOM", "LocalPSOM", "KernelPSOM", "Mapping", "Completion", "SearchOptions", "Status",
    "LagrangeBasis", "lagrange_basis", "nodes",
    "PSOMError", "ShapeError", "NonFiniteError", "NodeSetError", "MetricError",
    "NameMismatchError", "ModelFileError", "DTypeError", "OptionError", "ResourceError",
    "ModelTypeError", "CompletionError", "ConvergenceWarning", "ExtrapolationWarning",
    "set_memory_limit",
    "memory_limit",
    "load", "save", "suggest",
    "self_organize", "SelfOrganized", "adapt", "Adaptation", "fit", "LocalLinearMap",
    "topographic_product", "quantization_error", "topographic_error", "fold_fraction",
    "MetaPSOM", "FactorizedMetaPSOM", "TBox", "PSOMTBox", "FunctionTBox",
    "get_include", "get_cmake_dir",
]



#: The public submodules beyond the names in ``__all__`` (loaded on first access).
_SUBMODULES = ("baselines", "dask", "errors", "kinematics", "modulation", "multistart",
               "nodes", "persistence", "plot", "reproduce", "robotics", "sklearn", "tasks")

#: The internal modules that had public names before they were made private
#: (``psom.search`` -> ``psom._search``): the old names still import, with a
#: DeprecationWarning that says where their public names are.
_RENAMED = frozenset({"basis", "cli", "compiled", "evaluation", "fitting", "kernel",
                      "learning", "llm", "local", "manifold", "mapping", "meta", "rules",
                      "search", "tbox", "topology", "utils"})


def _warn_renamed(name: str, stacklevel: int) -> None:
    import warnings

    warnings.warn(f"psom.{name} is internal and was renamed psom._{name}; import the public "
                  f"names from psom itself (e.g. psom.PSOM, psom.Completion, psom.adapt) or "
                  f"from its public submodules", DeprecationWarning, stacklevel=stacklevel)


class _RenamedModules(_importlib_abc.MetaPathFinder, _importlib_abc.Loader):
    """The import hook behind `_RENAMED`: ``import psom.search`` binds the module
    ``psom._search`` itself (one module object, not a copy), after a DeprecationWarning."""

    def __init__(self) -> None:
        self._specs: dict[int, _ModuleSpec | None] = {}

    def find_spec(self, fullname: str, path: _std_typing.Sequence[str] | None = None,
                  target: _std_typing.Any = None) -> _ModuleSpec | None:
        package, _, name = fullname.partition(".")
        if package != __name__ or name not in _RENAMED:
            return None
        return _ModuleSpec(fullname, self)

    def create_module(self, spec: _ModuleSpec) -> _std_typing.Any:
        name = spec.name.partition(".")[2]
        # attributed to the import statement: warnings skips the import system's frames
        _warn_renamed(name, stacklevel=3)
        module = _importlib.import_module(f"{__name__}._{name}")
        self._specs[id(module)] = module.__spec__
        return module

    def exec_module(self, module: _std_typing.Any) -> None:
        # the import system stamped the alias spec on the module: give it its own back
        module.__spec__ = self._specs.pop(id(module))


if not any(isinstance(finder, _RenamedModules) for finder in _sys.meta_path):
    _sys.meta_path.append(_RenamedModules())


def __getattr__(name: str) -> object:
    """Load a public submodule on first access (``psom.plot.lattice(...)`` after ``import
    psom``), so ``import psom`` itself pulls in neither matplotlib, scikit-learn nor dask.

    The public submodules beyond the names in ``__all__``: baselines, dask, errors,
    kinematics, modulation, multistart, nodes, persistence, plot, reproduce, robotics,
    sklearn, tasks. The old names of the internal modules (``psom.search``) still resolve,
    with a DeprecationWarning.
    """
    if name in _SUBMODULES:
        return _importlib.import_module(f".{name}", __name__)
    if name in _RENAMED:  # ``psom.search`` without an import: warn here, for the caller
        _warn_renamed(name, stacklevel=3)
        module = _importlib.import_module(f"{__name__}._{name}")
        # not bound as an attribute, so each use goes through here (and warns)
        _sys.modules.setdefault(f"{__name__}.{name}", module)
        return module
    raise AttributeError(f"module 'psom' has no attribute {name!r}")


def __dir__() -> list[str]:
    """The public namespace: ``__all__``, the public submodules (loaded or not) and the
    dunders; not the internal modules (``psom._search`` ...) nor the deprecated aliases."""
    return sorted(set(__all__) | set(_SUBMODULES)
                  | {n for n in globals() if n.startswith("__") and n.endswith("__")})
