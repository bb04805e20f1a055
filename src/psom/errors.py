"""Exception and warning types raised by psom.

Every error about bad input is a subclass of `ValueError`, so callers that
already catch ``ValueError`` keep working, while those who want to tell the cases
apart can catch the specific type.
"""

from __future__ import annotations

__all__ = [
    "PSOMError",
    "ShapeError",
    "NonFiniteError",
    "NodeSetError",
    "MetricError",
    "NameMismatchError",
    "ModelFileError",
    "DTypeError",
    "OptionError",
    "ResourceError",
    "ModelTypeError",
    "CompletionError",
    "ConvergenceWarning",
    "ExtrapolationWarning",
]


class PSOMError(ValueError):
    """Base class of every input error raised by psom."""


class ShapeError(PSOMError):
    """An array has the wrong rank or length."""


class NonFiniteError(PSOMError):
    """An array holds NaN or infinity where only finite values are allowed."""


class NodeSetError(PSOMError):
    """A node axis is too short, not strictly increasing or not finite."""


class MetricError(PSOMError):
    """Metric weights (the diagonal of P) are negative, non-finite or select nothing."""


class NameMismatchError(PSOMError):
    """Component names are of the wrong count, duplicated or unknown."""


class ModelFileError(PSOMError):
    """A persisted model file is not a regular file, corrupt, truncated or of an unknown version."""


class DTypeError(PSOMError):
    """An array holds no real numbers: complex, datetime64, timedelta64, object or string data."""


class OptionError(PSOMError):
    """An argument has the wrong type or value: 2.7 for an integer, "no" for a boolean, ..."""


class ModelTypeError(PSOMError, TypeError):
    """An argument that must be a psom model (PSOM, MetaPSOM, ...) is of another type.

    Also a `TypeError`, as Python reports objects of the wrong type.
    """


class ResourceError(PSOMError):
    """An allocation would exceed the memory limit (see `psom.set_memory_limit`)."""


class ExtrapolationWarning(UserWarning):
    """Queries lie outside the domain the model was trained on, where a PSOM extrapolates."""


class ConvergenceWarning(UserWarning):
    """Some queries of a completion did not converge (see ``Completion.converged``)."""


class CompletionError(PSOMError):
    """A strict mapping met queries that did not match (see ``Completion.status``)."""
