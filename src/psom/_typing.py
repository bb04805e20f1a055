"""Type aliases shared by the package's annotations."""

from __future__ import annotations

from typing import TypeAlias, Union

import numpy as np

#: What the ``random_state`` parameters accept: passed to `numpy.random.default_rng`.
Seed: TypeAlias = Union[int, np.random.Generator, None]
