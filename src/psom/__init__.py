"""psom: Parameterized Self-Organizing Maps for rapid learning of smooth mappings.

The core is [`PSOM`][psom.PSOM]: a smooth m-dimensional manifold through a lattice of
reference vectors, used as a continuous associative memory that completes any
subset of known components (Walter & Ritter; J. Walter, *Rapid Learning in Robotics*).
"""

from . import nodes
from .basis import LagrangeBasis, lagrange_basis
from ._validation import memory_limit, set_memory_limit
from .errors import (CompletionError, ConvergenceWarning, DTypeError, ExtrapolationWarning,
                     MetricError, ModelFileError, ModelTypeError, NameMismatchError,
                     NodeSetError, NonFiniteError, OptionError, PSOMError, ResourceError,
                     ShapeError)
from .manifold import PSOM
from .local import LocalPSOM
from .mapping import Mapping
from .fitting import fit
from .learning import Adaptation, SelfOrganized, adapt, self_organize
from .llm import LocalLinearMap
from .topology import (fold_fraction, quantization_error, topographic_error,
                       topographic_product)
from .persistence import load, save
from .kernel import KernelPSOM, suggest
from .meta import FactorizedMetaPSOM, MetaPSOM
from .tbox import FunctionTBox, PSOMTBox, TBox
from .search import Completion, SearchOptions, Status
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



def __getattr__(name: str) -> object:
    """Load a public submodule on first access (``psom.plot.lattice(...)`` after ``import
    psom``), so ``import psom`` itself pulls in neither matplotlib, scikit-learn nor dask.

    The public submodules beyond the names in ``__all__``: baselines, dask, errors,
    kinematics, modulation, multistart, nodes, persistence, plot, reproduce, robotics,
    sklearn, tasks.
    """
    if name in ("baselines", "dask", "errors", "kinematics", "modulation", "multistart", "nodes",
                "persistence", "plot", "reproduce", "robotics", "sklearn", "tasks"):
        import importlib

        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'psom' has no attribute {name!r}")
