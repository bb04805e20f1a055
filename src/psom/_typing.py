"""Type aliases shared by the package's annotations."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TypeAlias

import numpy as np
from numpy.typing import NDArray

#: What the ``random_state`` parameters accept: passed to `numpy.random.default_rng`.
Seed: TypeAlias = int | np.random.Generator | None

#: Selected embedding components: an index, a name, a sequence of them, or None (all).
Components: TypeAlias = int | str | Sequence[int | str] | NDArray[np.integer] | None
