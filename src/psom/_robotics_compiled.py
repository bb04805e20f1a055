"""Exact IK refinement of a serial revolute chain, compiled with numba.

`psom.robotics` describes a robot's chain (its fixed joints frozen, its tool appended)
as constant transforms between joint rotations: T(q) = C_0 R_0(s_0 q_0) C_1 ... C_n,
R_i a rotation about the x, y or z axis of its frame, s_i = -1 for a flipped joint.
`solve` runs, per goal frame and in one compiled loop over the batch, the
Levenberg-Marquardt iteration of the toolbox's ``ETS.ik_LM`` (the same error vector,
the same damping rules "chan" and "wampler", the same whole-turn wrapping into the
limits) from a start configuration, then measures the answer's position and rotation
errors on the same forward kinematics. From a PSOM start it takes one to three steps, a
few microseconds, where a call into the toolbox costs tens (its Python wrapper).

`ik` runs the PSOM's compiled completion (`psom.compiled.complete_rows`) and `solve`
in one call. numba's on-disk cache keys each function on the source of its own module
only, so after a change to `psom.compiled` or `psom._numba_evaluation` in a working
copy, clear the cache (``__pycache__/_robotics_compiled.*.nb*``) before running this
module; an installed release has fresh files and no stale entries.

The helpers allocate nothing and are compiled without reference counting
(`psom._numba_evaluation.kernel`). numba is an optional dependency
(``pip install "psom[fast]"``); this module is imported only when it is installed.
"""

from __future__ import annotations

import math
from typing import Any, TypeAlias

import numba
import numpy as np
from numpy.typing import NDArray

from ._numba_evaluation import kernel
from .compiled import complete_rows, pivoted_solve

#: The kernels' arrays (float64 or int64, C-contiguous); numba reads no annotation.
Array: TypeAlias = NDArray[Any]

__all__ = ["frame_errors", "ik", "pack", "rigid", "solve"]

#: Below this norm of the rotation error's skew part the angle-axis formula is
#: ill-conditioned; the toolbox switches there too (to an eigen-decomposition).
SKEW_SMALL = 1e-6


@kernel
def _times(T: Array, C: Array, scratch: Array) -> None:
    """T := T @ C for rigid transforms (the bottom row stays [0 0 0 1])."""
    for r in range(3):
        for c in range(4):
            scratch[r, c] = T[r, 0] * C[0, c] + T[r, 1] * C[1, c] + T[r, 2] * C[2, c]
        scratch[r, 3] += T[r, 3]
    for r in range(3):
        for c in range(4):
            T[r, c] = scratch[r, c]


@kernel
def _rotate(T: Array, axis: int, angle: float) -> None:
    """T := T @ R_axis(angle): two of T's rotation columns turn in their plane."""
    a, b = (1, 2) if axis == 0 else ((2, 0) if axis == 1 else (0, 1))
    c, s = math.cos(angle), math.sin(angle)
    for r in range(3):
        ta, tb = T[r, a], T[r, b]
        T[r, a] = c * ta + s * tb
        T[r, b] = c * tb - s * ta


@kernel
def _forward(q: Array, consts: Array, axes: Array, signs: Array, T: Array, J: Array,
             scratch: Array) -> None:
    """Tool frame T (4, 4) at q and the base-frame Jacobian J (6, n)."""
    n = axes.size
    for r in range(4):
        for c in range(4):
            T[r, c] = consts[0, r, c]
    for i in range(n):
        # joint i turns about its frame's axis: keep axis and origin, cross them below
        for r in range(3):
            J[3 + r, i] = signs[i] * T[r, axes[i]]
            J[r, i] = T[r, 3]
        _rotate(T, axes[i], signs[i] * q[i])
        _times(T, consts[i + 1], scratch)
    for i in range(n):
        dx, dy, dz = T[0, 3] - J[0, i], T[1, 3] - J[1, i], T[2, 3] - J[2, i]
        wx, wy, wz = J[3, i], J[4, i], J[5, i]
        J[0, i] = wy * dz - wz * dy
        J[1, i] = wz * dx - wx * dz
        J[2, i] = wx * dy - wy * dx


@kernel
def _error(T: Array, G: Array, e: Array, R: Array) -> None:
    """The toolbox's error vector of frame T against goal G: position difference and the
    angle-axis vector of G_R T_R^T (R, 3 x 3: scratch)."""
    for r in range(3):
        e[r] = G[r, 3] - T[r, 3]
        for c in range(3):
            R[r, c] = G[r, 0] * T[c, 0] + G[r, 1] * T[c, 1] + G[r, 2] * T[c, 2]
    lx, ly, lz = R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]
    norm = math.sqrt(lx * lx + ly * ly + lz * lz)
    trace = R[0, 0] + R[1, 1] + R[2, 2]
    if norm >= SKEW_SMALL:
        scale = math.atan2(norm, trace - 1.0) / norm
        e[3], e[4], e[5] = scale * lx, scale * ly, scale * lz
    elif trace > 0.0:
        # near the identity the angle-axis vector is half the skew part
        e[3], e[4], e[5] = 0.5 * lx, 0.5 * ly, 0.5 * lz
    else:
        # near a half turn: the axis is the longest column of R + I
        best, col = -1.0, 0
        for c in range(3):
            length = (R[0, c] + (c == 0)) ** 2 + (R[1, c] + (c == 1)) ** 2 \
                + (R[2, c] + (c == 2)) ** 2
            if length > best:
                best, col = length, c
        scale = math.atan2(norm, trace - 1.0) / math.sqrt(best)
        for r in range(3):
            e[3 + r] = scale * (R[r, col] + (r == col))


@kernel
def _frame_errors(T: Array, G: Array, R: Array) -> tuple[float, float]:
    """Position distance and rotation angle between T and G (as psom.robotics measures;
    R, 3 x 3: scratch)."""
    dx, dy, dz = T[0, 3] - G[0, 3], T[1, 3] - G[1, 3], T[2, 3] - G[2, 3]
    for r in range(3):
        for c in range(3):
            R[r, c] = G[0, r] * T[0, c] + G[1, r] * T[1, c] + G[2, r] * T[2, c]
    sx, sy, sz = R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]
    angle = math.atan2(0.5 * math.sqrt(sx * sx + sy * sy + sz * sz),
                       0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0))
    return math.sqrt(dx * dx + dy * dy + dz * dz), angle


@kernel
def _wrap(q: Array, lower: Array, upper: Array) -> None:
    """Move revolute angles outside their limits by whole turns where that brings them
    inside (the pose is unchanged)."""
    turn = 2.0 * math.pi
    for j in range(q.size):
        angle = q[j]
        if angle < lower[j]:
            angle += turn * math.ceil((lower[j] - angle) / turn)
        elif angle > upper[j]:
            angle -= turn * math.ceil((angle - upper[j]) / turn)
        if lower[j] <= angle <= upper[j]:
            q[j] = angle


@numba.njit(cache=True, nogil=True)
def rigid(A: Array, tol: float) -> bool:
    """True if every transform of A (B, 4, 4) is finite, with |R^T R - I| and
    |bottom row - [0 0 0 1]| at most ``tol`` element-wise and det R >= 0."""
    for b in range(A.shape[0]):
        for r in range(4):
            for c in range(4):
                if not math.isfinite(A[b, r, c]):
                    return False
        for r in range(3):
            for c in range(3):
                dot = A[b, 0, r] * A[b, 0, c] + A[b, 1, r] * A[b, 1, c] + A[b, 2, r] * A[b, 2, c]
                if abs(dot - (r == c)) > tol:
                    return False
        for c in range(4):
            if abs(A[b, 3, c] - (c == 3)) > tol:
                return False
        det = A[b, 0, 0] * (A[b, 1, 1] * A[b, 2, 2] - A[b, 1, 2] * A[b, 2, 1]) \
            - A[b, 0, 1] * (A[b, 1, 0] * A[b, 2, 2] - A[b, 1, 2] * A[b, 2, 0]) \
            + A[b, 0, 2] * (A[b, 1, 0] * A[b, 2, 1] - A[b, 1, 1] * A[b, 2, 0])
        if det < 0.0:
            return False
    return True


@numba.njit(cache=True, nogil=True)
def solve(consts: Array, axes: Array, signs: Array, goals: Array, start: Array, lower: Array,
          upper: Array, weights: Array, damping: float, proportional: bool, residual_tol: float,
          max_iter: int, tol: float, template: Array, columns: Array, q_out: Array,
          success: Array, evaluations: Array, position: Array, angle: Array) -> None:
    """Refine ``start`` (B, n) towards ``goals`` (B, 4, 4); write the answers and errors.

    Per target, from the start clipped to [lower, upper]: up to ``max_iter`` evaluations
    of E = 1/2 e^T W e (W = diag(weights)); E < ``residual_tol`` ends the search, which
    is solved if the answer, wrapped by whole turns, lies inside [lower, upper]; otherwise
    a step q += (J^T W J + lambda I)^-1 J^T W e with lambda = damping * E
    (``proportional``, the toolbox's "chan") or damping ("wampler").
    ``q_out`` (B, len(template)): ``template`` with ``columns`` set to the refined answer
    where solved, else to the clipped start. ``success``: solved, with the position error
    and (if ``weights`` count rotation) the rotation angle at most ``tol``.
    ``evaluations`` counts the error evaluations (0 when ``max_iter`` is 0: the errors of
    the start only); ``position``, ``angle`` are the errors of the answer.
    """
    B, n = start.shape
    T = np.empty((4, 4))
    scratch = np.zeros((3, 4))
    J = np.empty((6, n))
    e = np.empty(6)
    A = np.empty((n, n))
    g = np.empty(n)
    dq = np.empty(n)
    q = np.empty(n)
    answer = np.empty(n)
    R = np.empty((3, 3))
    for b in range(B):
        G = goals[b]
        for j in range(n):
            answer[j] = min(max(start[b, j], lower[j]), upper[j])
        q[:] = answer
        solved = False
        evaluations[b] = 0
        for it in range(1, max_iter + 1):
            _forward(q, consts, axes, signs, T, J, scratch)
            _error(T, G, e, R)
            E = 0.0
            for r in range(6):
                E += 0.5 * weights[r] * e[r] * e[r]
            evaluations[b] = it
            if E < residual_tol:
                _wrap(q, lower, upper)
                solved = True
                for j in range(n):
                    solved &= lower[j] <= q[j] <= upper[j]
                break
            lam = damping * E if proportional else damping
            for i in range(n):
                acc = 0.0
                for r in range(6):
                    acc += J[r, i] * weights[r] * e[r]
                g[i] = acc
                for c in range(i, n):
                    acc = 0.0
                    for r in range(6):
                        acc += J[r, i] * weights[r] * J[r, c]
                    A[i, c] = acc
                    A[c, i] = acc
                A[i, i] += lam
            dq[:] = g
            finite = pivoted_solve(A, dq)
            for j in range(n):
                q[j] += dq[j]
                finite &= math.isfinite(q[j])
            if not finite:
                break
        if solved:
            answer[:] = q
        _forward(answer, consts, axes, signs, T, J, scratch)
        position[b], angle[b] = _frame_errors(T, G, R)
        success[b] = solved and position[b] <= tol and (weights[3] == 0.0 or angle[b] <= tol)
        q_out[b] = template
        for j in range(n):
            q_out[b, columns[j]] = answer[j]


def frame_errors(tables: tuple[Array, Array, Array], goals: Array,
                 q: Array) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Position distance and rotation angle (B,) each between the chain's frames at
    q (B, n) and ``goals`` (B, 4, 4); ``tables`` = (consts, axes, signs) of `solve`."""
    B, n = q.shape
    position, angle = np.empty(B), np.empty(B)
    unbounded = np.full(n, np.inf)
    solve(*tables, goals, np.ascontiguousarray(q, dtype=np.float64), -unbounded, unbounded,
          np.ones(6), 1.0, True, 0.0, 0, 0.0, np.zeros(n), np.arange(n), np.empty((B, n)),
          np.empty(B, dtype=np.bool_), np.empty(B, dtype=np.int64), position, angle)
    return position, angle


def pack(tables: tuple[Array, Array, Array], lower: Array, upper: Array, weights: Array,
         damping: float, proportional: bool, template: Array, columns: Array,
         features: Array, joints: Array) -> tuple[Array, Array]:
    """The chain and the solve's settings as two flat buffers (floats, ints) for `ik`.

    ``tables``, ``lower`` ... ``columns`` as for `solve`; ``features``: the column of the
    PSOM's queries that takes each pose component (position, approach, normal, as
    `psom.kinematics.pose_vectors` orders them; 3 or 9); ``joints``: the column of the
    completion's rows that holds each chain joint's answer.
    """
    consts, axes, signs = tables
    floats = np.concatenate([[float(damping)], consts.ravel(), signs, lower, upper, weights,
                             template]).astype(np.float64)
    ints = np.concatenate([[axes.size, template.size, features.size, int(proportional)], axes,
                           columns, features, joints]).astype(np.int64)
    return floats, ints


@numba.njit(cache=True, nogil=True)
def ik(F: Array, I: Array, metric: Array, chain_floats: Array, chain_ints: Array, goals: Array,
       rigid_tol: float, residual_tol: float, max_iter: int, tol: float, out: Array) -> bool:
    """PSOM completion of the goal frames (B, 4, 4), then `solve` from its answers: one
    compiled call for a batch or for a single target. False (nothing done) if a goal is
    not a rigid transform to ``rigid_tol`` (see `rigid`).

    F, I: the PSOM's prepared completion (``PreparedCompletion.buffers``), ``metric`` its
    inputs' metric; ``chain_floats``, ``chain_ints``: `pack`'s buffers. Row b of ``out``
    (B, width + n_robot + 4, width = ``PreparedCompletion.width``): the completion's row,
    then as `solve` gives them the whole-robot answer, its position and rotation errors,
    success (1 or 0) and the refinement's evaluations (``max_iter`` 0: the PSOM's
    answers, with their errors).
    """
    if not rigid(goals, rigid_tol):
        return False
    n, n_robot, n_features, proportional = chain_ints[0], chain_ints[1], chain_ints[2], \
        chain_ints[3] != 0
    axes = chain_ints[4:4 + n]
    columns = chain_ints[4 + n:4 + 2 * n]
    features = chain_ints[4 + 2 * n:4 + 2 * n + n_features]
    joints = chain_ints[4 + 2 * n + n_features:4 + 3 * n + n_features]
    damping = chain_floats[0]
    o = 1 + 16 * (n + 1)
    consts = chain_floats[1:o].reshape((n + 1, 4, 4))
    signs, lower, upper = chain_floats[o:o + n], chain_floats[o + n:o + 2 * n], \
        chain_floats[o + 2 * n:o + 3 * n]
    weights = chain_floats[o + 3 * n:o + 3 * n + 6]
    template = chain_floats[o + 3 * n + 6:o + 3 * n + 6 + n_robot]
    B = goals.shape[0]
    width = out.shape[1] - n_robot - 4
    x = np.empty((B, n_features))
    for b in range(B):
        for f in range(n_features):
            group = f // 3
            # position (column 3), approach (2), normal (0): the book's pose space
            column = 3 if group == 0 else (2 if group == 1 else 0)
            x[b, features[f]] = goals[b, f % 3, column]
    rows = np.empty((B, width))
    complete_rows(F, I, x, metric, rows)
    start = np.empty((B, n))
    for b in range(B):
        for j in range(n):
            start[b, j] = rows[b, joints[j]]
    q = np.empty((B, n_robot))
    success = np.empty(B, dtype=np.bool_)
    evaluations = np.empty(B, dtype=np.int64)
    position, angle = np.empty(B), np.empty(B)
    solve(consts, axes, signs, goals, start, lower, upper, weights, damping, proportional,
          residual_tol, max_iter, tol, template, columns, q, success, evaluations, position,
          angle)
    for b in range(B):
        out[b, :width] = rows[b]
        out[b, width:width + n_robot] = q[b]
        out[b, width + n_robot] = position[b]
        out[b, width + n_robot + 1] = angle[b]
        out[b, width + n_robot + 2] = success[b]
        out[b, width + n_robot + 3] = evaluations[b]
    return True
