"""Fixtures shared by the test modules (the planar arm's map itself is in planar_arm.py,
importable as a module by the tests that build their own models from it).

Long tests carry the ``slow`` marker: the default run (the README's test command, as CI
runs it) includes them; ``python -m pytest -m "not slow"`` is the fast run while working.
"""

import pytest

from planar_arm import arm
from psom import PSOM


@pytest.fixture(scope="module")
def arm_model():
    """The planar arm as a 4x4 Chebyshev PSOM over (q1, q2, x, y), q1 in [0, 1.5] and q2
    in [0.3, 2] (one per test module: tests that adapt it change only their module's)."""
    return PSOM.from_function(arm, [(0.0, 1.5), (0.3, 2.0)], (4, 4), spacing="chebyshev",
                              names=["q1", "q2", "x", "y"])
