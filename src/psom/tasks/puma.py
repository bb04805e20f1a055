"""The Puma 560 inverse kinematics tasks of the book (Sect. 8.2-8.4).

Units of this task layer follow the book's tables: positions (and tool lengths) in
millimetres, joint angles in radians, approach and normal vectors dimensionless.
The default metric of the PSOM (Eq. 8.3) makes the completion independent of that
choice; only the reported errors carry the unit.

Two problems:

* the 3-DOF problem: joints 1-3 in the book's ranges, wrist fixed at mid range,
  embedding x = (q1, q2, q3, rx, ry, rz) (Table 8.3);
* the 6-DOF problem: all six joints, embedding x = (q1..q6, r, a, n), 15-D, with
  inputs r + a + n (Table 8.2).

A `PumaProblem` generates training data (``build``), random test sets
(``sample_angles``, ``queries``) and measures the pose deviations of predicted
angles after the true forward kinematics (``deviations``, ``position_error``).

Examples
--------
>>> model, problem = inverse_3dof_problem(4, "chebyshev")
>>> q = problem.sample_angles(20, np.random.default_rng(0))
>>> result = model.complete(problem.queries(q), margin=0.1)
>>> bool(problem.position_error(problem.angles(result.x), problem.queries(q)).max() < 20.0)
True
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import PSOMError, ShapeError
from ..kinematics import PUMA_BOOK_RANGES_DEG, DHChain, puma560
from .._manifold import PSOM
from .._search import Completion, SearchOptions

__all__ = ["ANGLE_NAMES", "POSE_NAMES", "PumaProblem", "best_of_starts", "inverse_3dof_problem",
           "inverse_6dof_problem", "puma_problem"]

ANGLE_NAMES = ("q1", "q2", "q3", "q4", "q5", "q6")
#: Names of the pose components: position r (mm), approach a, normal n.
POSE_NAMES = ("rx", "ry", "rz", "ax", "ay", "az", "nx", "ny", "nz")


@dataclass(frozen=True)
class PumaProblem:
    """An inverse Puma kinematics problem: which joints move, what the embedding holds.

    Attributes
    ----------
    chain : DHChain
        The arm (metres, radians) including its tool.
    dof : int
        Number of moving joints (the first ``dof``); the others stay at ``wrist``.
    orientation : bool
        Whether the embedding holds approach and normal vectors besides the position.
    wrist : ndarray, shape (6 - dof,)
        Fixed angles of the non-moving joints (radians).
    ranges : ndarray, shape (dof, 2)
        Working ranges of the moving joints (radians).
    """

    chain: DHChain
    dof: int
    orientation: bool
    wrist: NDArray[np.float64]
    ranges: NDArray[np.float64]

    @property
    def angle_names(self) -> tuple[str, ...]:
        return ANGLE_NAMES[:self.dof]

    @property
    def feature_names(self) -> tuple[str, ...]:
        return POSE_NAMES if self.orientation else POSE_NAMES[:3]

    @property
    def names(self) -> tuple[str, ...]:
        """All embedding components: angles first, then the pose features."""
        return self.angle_names + self.feature_names

    @property
    def d(self) -> int:
        return len(self.names)

    def full_angles(self, q: ArrayLike) -> NDArray[np.float64]:
        """(..., dof) moving-joint angles to the (..., 6) angles of the whole arm."""
        q = self._check_angles(q)
        wrist = np.broadcast_to(self.wrist, q.shape[:-1] + self.wrist.shape)
        return np.concatenate([q, wrist], axis=-1)

    def features(self, q: ArrayLike) -> NDArray[np.float64]:
        """Pose features (r in mm[, a, n]) of angles q, shape (..., dof) to (..., 3 or 9)."""
        full = self.full_angles(q)
        if self.orientation:
            pose = self.chain.pose(full)
            pose[..., :3] *= 1000.0
            return pose
        return 1000.0 * self.chain.position(full)

    def embed(self, q: ArrayLike) -> NDArray[np.float64]:
        """Embedding vectors x = (q, features(q)), shape (..., d)."""
        q = self._check_angles(q)
        return np.concatenate([q, self.features(q)], axis=-1)

    def build(self, shape: ArrayLike, spacing: str = "equidistant") -> PSOM:
        """A PSOM sampled on a joint-angle grid over ``ranges`` (Sect. 8.2).

        Parameters
        ----------
        shape : int or sequence of dof int
            Nodes per axis (an int means the same count on every axis).
        spacing : {"equidistant", "chebyshev"}
            Border-inclusive ("bounded") samples, or the Chebyshev zeros of T_n.
        """
        shape = np.broadcast_to(np.asarray(shape, dtype=int), (self.dof,))
        return PSOM.from_function(self.features, self.ranges, tuple(shape), spacing=spacing,
                                  names=self.names)

    def sample_angles(self, n: int, rng: np.random.Generator) -> NDArray[np.float64]:
        """``n`` angle vectors drawn uniformly in ``ranges``, shape (n, dof)."""
        lo, hi = self.ranges[:, 0], self.ranges[:, 1]
        return lo + (hi - lo) * rng.random((int(n), self.dof))

    def queries(self, q: ArrayLike) -> NDArray[np.float64]:
        """Completion queries for the poses of ``q``: angles NaN (unknown), features given.

        Returns
        -------
        ndarray, shape (B, d)
        """
        X = np.atleast_2d(self.embed(q)).copy()
        X[:, :self.dof] = np.nan
        return X

    def angles(self, x: ArrayLike) -> NDArray[np.float64]:
        """The angle components of completed vectors, shape (B, d) to (B, dof)."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        if x.shape[-1] != self.d:
            raise ShapeError(f"vectors must have {self.d} components {self.names}, got {x.shape}")
        return x[:, :self.dof]

    def deviations(self, q_pred: ArrayLike, targets: ArrayLike) -> dict[str, NDArray[np.float64]]:
        """Pose deviations of predicted angles, after the true forward kinematics.

        Parameters
        ----------
        q_pred : array_like, shape (B, dof)
            Predicted joint angles.
        targets : array_like, shape (B, d) or (B, 3 or 9)
            The goal poses: embedding vectors (angles ignored) or pose features only.

        Returns
        -------
        dict
            ``"position"`` (B, 3) in mm, and with orientation ``"approach"`` and
            ``"normal"`` (B, 3): attained minus goal.
        """
        q_pred = np.atleast_2d(self._check_angles(q_pred))
        goal = np.atleast_2d(np.asarray(targets, dtype=float))
        k = len(self.feature_names)
        if goal.shape[-1] not in (k, self.d) or goal.shape[0] != q_pred.shape[0]:
            raise ShapeError(f"targets must have shape ({q_pred.shape[0]}, {self.d}) or "
                             f"({q_pred.shape[0]}, {k}), got {goal.shape}")
        diff = self.features(q_pred) - goal[:, -k:]
        keys = ("position", "approach", "normal")[:k // 3]
        return {key: diff[:, 3 * i:3 * i + 3] for i, key in enumerate(keys)}

    def position_error(self, q_pred: ArrayLike, targets: ArrayLike) -> NDArray[np.float64]:
        """Cartesian distance |r(q_pred) - r_goal| in mm, shape (B,)."""
        return np.linalg.norm(self.deviations(q_pred, targets)["position"], axis=1)

    def _check_angles(self, q: ArrayLike) -> NDArray[np.float64]:
        q = np.asarray(q, dtype=float)
        if q.ndim == 0 or q.shape[-1] != self.dof:
            raise ShapeError(f"angles must have shape (..., {self.dof}), got {q.shape}")
        return q


def puma_problem(dof: int = 6, *, tool_lz: float = 0.0, variant: str = "fgl") -> PumaProblem:
    """The book's Puma problem with ``dof`` moving joints (3 or 6).

    Parameters
    ----------
    dof : {3, 6}
        3: joints 1-3 move, the wrist stays at mid range (0, -45, 90) deg and the
        embedding holds the position only; 6: all joints move and the embedding holds
        position, approach and normal.
    tool_lz : float
        Tool length along the last z axis in mm (the book uses 0 and 200).
    variant : {"fgl", "corke"}
        The parameter set of [`psom.kinematics.puma560`][]; the book's numbers are
        reproduced with "fgl".

    Examples
    --------
    >>> puma_problem(6, tool_lz=200.0).names[:8]
    ('q1', 'q2', 'q3', 'q4', 'q5', 'q6', 'rx', 'ry')
    """
    if dof not in (3, 6):
        raise PSOMError(f"dof must be 3 or 6, got {dof!r}")
    ranges = np.radians(PUMA_BOOK_RANGES_DEG)
    return PumaProblem(chain=puma560(variant, tool_lz=tool_lz / 1000.0), dof=dof,
                       orientation=dof == 6, wrist=ranges[dof:].mean(axis=1),
                       ranges=ranges[:dof])


def inverse_3dof_problem(n: int = 3, spacing: str = "equidistant", *,
                         variant: str = "fgl") -> tuple[PSOM, PumaProblem]:
    """The 3-DOF problem of Table 8.3 and an n x n x n PSOM for it.

    Examples
    --------
    >>> model, problem = inverse_3dof_problem(3)
    >>> model.shape, model.names
    ((3, 3, 3), ('q1', 'q2', 'q3', 'rx', 'ry', 'rz'))
    """
    problem = puma_problem(3, variant=variant)
    return problem.build(n, spacing), problem


def inverse_6dof_problem(n: int = 3, spacing: str = "equidistant", *, tool_lz: float = 0.0,
                         variant: str = "fgl") -> tuple[PSOM, PumaProblem]:
    """The 6-DOF problem of Table 8.2 (15-D embedding, tool length in mm) and an n^6 PSOM.

    Examples
    --------
    >>> model, problem = inverse_6dof_problem(3, "chebyshev", tool_lz=200.0)
    >>> model.shape, model.d
    ((3, 3, 3, 3, 3, 3), 15)
    """
    problem = puma_problem(6, tool_lz=tool_lz, variant=variant)
    return problem.build(n, spacing), problem


def best_of_starts(model: PSOM, x: ArrayLike, n_starts: int, **options: Any
                   ) -> tuple[Completion, NDArray[np.float64]]:
    """Complete from each of the ``n_starts`` nearest nodes and keep the lowest cost.

    Parameters
    ----------
    model : PSOM
    x : array_like, shape (B, d)
        Queries (NaN = unknown), default metric.
    n_starts : int
        Start from the nearest, second nearest, ... node (each shifted inward, Eq. 5.2).
    **options
        Fields of [`psom.SearchOptions`][].

    Returns
    -------
    best : Completion
        Per query the completion of lowest cost.
    costs : ndarray, shape (n_starts, B)
        The final cost from each start (row 0: the single nearest start).
    """
    X = np.atleast_2d(np.asarray(x, dtype=float))
    P = np.where(np.isnan(X), 0.0, model.metric_weights)
    opts = SearchOptions.from_keywords(options, best_of_starts)
    runs = []
    for rank in range(int(n_starts)):
        s0 = model.ranked_starts(X, P, rank, opts)
        runs.append(model.complete(X, s0=s0, **options))
    return Completion.lowest_cost(runs), np.stack([r.cost for r in runs])
