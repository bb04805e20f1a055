"""A two-link planar arm (links 1 and 0.8): the small forward map several test modules use."""

import numpy as np


def arm(q, second=0.8):
    """(N, 2) joint angles to (N, 2) tool positions; ``second``: the second link's length."""
    a, b = q[:, 0], q[:, 0] + q[:, 1]
    return np.c_[np.cos(a) + second * np.cos(b), np.sin(a) + second * np.sin(b)]
