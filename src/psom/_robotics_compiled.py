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

numba is an optional dependency (``pip install "psom[fast]"``); this module is imported
only when it is installed.
"""

from __future__ import annotations

import math
from typing import Any, TypeAlias

import numba
import numpy as np
from numpy.typing import NDArray

from .compiled import pivoted_solve

#: The kernels' arrays (float64 or int64, C-contiguous); numba reads no annotation.
Array: TypeAlias = NDArray[Any]

__all__ = ["frame_errors", "rigid", "solve"]

#: Below this norm of the rotation error's skew part the angle-axis formula is
#: ill-conditioned; the toolbox switches there too (to an eigen-decomposition).
SKEW_SMALL = 1e-6


@numba.njit(cache=True, nogil=True)
def _times(T: Array, C: Array, scratch: Array) -> None:
    """T := T @ C for rigid transforms (the bottom row stays [0 0 0 1])."""
    for r in range(3):
        for c in range(4):
            scratch[r, c] = T[r, 0] * C[0, c] + T[r, 1] * C[1, c] + T[r, 2] * C[2, c]
        scratch[r, 3] += T[r, 3]
    for r in range(3):
        for c in range(4):
            T[r, c] = scratch[r, c]


@numba.njit(cache=True, nogil=True)
def _rotate(T: Array, axis: int, angle: float) -> None:
    """T := T @ R_axis(angle): two of T's rotation columns turn in their plane."""
    a, b = (1, 2) if axis == 0 else ((2, 0) if axis == 1 else (0, 1))
    c, s = math.cos(angle), math.sin(angle)
    for r in range(3):
        ta, tb = T[r, a], T[r, b]
        T[r, a] = c * ta + s * tb
        T[r, b] = c * tb - s * ta


@numba.njit(cache=True, nogil=True)
def _forward(q: Array, consts: Array, axes: Array, signs: Array, T: Array, J: Array,
             scratch: Array) -> None:
    """Tool frame T (4, 4) at q and the base-frame Jacobian J (6, n)."""
    n = axes.size
    T[:, :] = consts[0]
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


@numba.njit(cache=True, nogil=True)
def _error(T: Array, G: Array, e: Array) -> None:
    """The toolbox's error vector of frame T against goal G: position difference and the
    angle-axis vector of G_R T_R^T."""
    R = np.empty((3, 3))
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


@numba.njit(cache=True, nogil=True)
def _frame_errors(T: Array, G: Array) -> tuple[float, float]:
    """Position distance and rotation angle between T and G (as psom.robotics measures)."""
    dx, dy, dz = T[0, 3] - G[0, 3], T[1, 3] - G[1, 3], T[2, 3] - G[2, 3]
    R = np.empty((3, 3))
    for r in range(3):
        for c in range(3):
            R[r, c] = G[0, r] * T[0, c] + G[1, r] * T[1, c] + G[2, r] * T[2, c]
    sx, sy, sz = R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]
    angle = math.atan2(0.5 * math.sqrt(sx * sx + sy * sy + sz * sz),
                       0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0))
    return math.sqrt(dx * dx + dy * dy + dz * dz), angle


@numba.njit(cache=True, nogil=True)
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
    for b in range(B):
        G = goals[b]
        for j in range(n):
            answer[j] = min(max(start[b, j], lower[j]), upper[j])
        q[:] = answer
        solved = False
        evaluations[b] = 0
        for it in range(1, max_iter + 1):
            _forward(q, consts, axes, signs, T, J, scratch)
            _error(T, G, e)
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
        position[b], angle[b] = _frame_errors(T, G)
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
