"""Exact IK refinement of a serial revolute chain: the Python front of the C++ core.

`psom.robotics` describes a robot's chain (its fixed joints frozen, its tool appended)
as constant transforms between joint rotations: T(q) = C_0 R_0(s_0 q_0) C_1 ... C_n,
R_i a rotation about the x, y or z axis of its frame, s_i = -1 for a flipped joint.
The kernels live in ``cpp/include/psom/robotics.hpp`` (bound as ``psom._core.RobotChain``,
``RobotArm``, ``RobotIK``): `solve` runs, per goal frame and in one C++ loop over the
batch (threads, the GIL released), the Levenberg-Marquardt iteration of the toolbox's
``ETS.ik_LM`` (the same error vector, the same damping rules "chan" and "wampler", the
same whole-turn wrapping into the limits) from a start configuration, then measures the
answer's position and rotation errors on the same forward kinematics. From a PSOM start
it takes one to three steps, a few microseconds, where a call into the toolbox costs tens
(its Python wrapper).

`inverse_kinematics` binds a PSOM's prepared completion (`psom._compiled.PreparedCompletion`)
and an arm into one ``RobotIK``, whose ``run`` completes and refines a batch of goal frames
in one call, the C++ API's `psom::robotics::InverseKinematics`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _core

__all__ = ["arm", "chain", "frame_errors", "inverse_kinematics", "rigid"]

#: (C_0 .. C_n as (n + 1, 4, 4), axis codes (n,) int64, signs (n,)): a chain's tables.
Tables = tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]


def rigid(A: NDArray[np.float64], tol: float) -> bool:
    """True if every transform of A (B, 4, 4) is finite, with |R^T R - I| and
    |bottom row - [0 0 0 1]| at most ``tol`` element-wise and det R >= 0."""
    return bool(_core.robotics_first_non_rigid(A, tol) < 0)


def chain(tables: Tables) -> Any:
    """The C++ chain (``psom._core.RobotChain``) of a chain's tables."""
    consts, axes, signs = tables
    return _core.RobotChain(np.ascontiguousarray(consts, dtype=np.float64),
                            np.ascontiguousarray(axes, dtype=np.int64),
                            np.ascontiguousarray(signs, dtype=np.float64))


def frame_errors(tables: Tables | Any, goals: NDArray[np.float64],
                 q: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Position distance and rotation angle (B,) each between the chain's frames at
    q (B, n) and ``goals`` (B, 4, 4); ``tables``: a chain's tables or its C++ chain."""
    robot = chain(tables) if isinstance(tables, tuple) else tables
    position, angle = np.empty(q.shape[0]), np.empty(q.shape[0])
    robot.frame_errors(np.ascontiguousarray(goals, dtype=np.float64),
                       np.ascontiguousarray(q, dtype=np.float64), position, angle)
    return position, angle


def arm(robot_chain: Any, lower: NDArray[np.float64], upper: NDArray[np.float64],
        weights: NDArray[np.float64], damping: float, proportional: bool,
        template: NDArray[np.float64], columns: NDArray[Any]) -> Any:
    """The refining arm (``psom._core.RobotArm``): the chain, its joints' limits, the
    weights of the 6-vector of position and rotation errors, the damping (``proportional``:
    the toolbox's "chan", lambda = damping E; else "wampler", lambda = damping), and a
    whole-robot configuration ``template`` whose ``columns`` the chain's joints fill in."""
    return _core.RobotArm(robot_chain, _f(lower), _f(upper), _f(weights), bool(proportional),
                          float(damping), _f(template),
                          np.ascontiguousarray(columns, dtype=np.int64))


def inverse_kinematics(prepared: Any, metric: NDArray[np.float64], robot_arm: Any,
                       features: NDArray[Any], joints: NDArray[Any]) -> Any:
    """``psom._core.RobotIK``: the completion ``prepared`` (a `psom._compiled.PreparedCompletion`)
    with its metric (k,) or (1, k), then the refinement on ``robot_arm``.

    ``features``: the query slot of each pose component (position, approach, normal, as
    `psom.kinematics.pose_vectors` orders them; 3 or 9); ``joints``: the column of the
    completion's rows that holds each chain joint's answer. ``RobotIK.run(goals,
    rigid_tol, residual_tol, max_iter, tol, out, workers)`` writes row b of ``out``
    (B, ``row_width``): the completion's row (``width``), then the whole-robot answer, its
    position and rotation errors, success (1 or 0) and the refinement's evaluations
    (``max_iter`` 0: the PSOM's answers with their errors), and returns -1, or the index
    of the first goal that is not a rigid transform to ``rigid_tol`` (nothing done then).
    """
    return _core.RobotIK(prepared.core, _f(np.ravel(metric)), robot_arm,
                         np.ascontiguousarray(features, dtype=np.int64),
                         np.ascontiguousarray(joints, dtype=np.int64))


def _f(a: Any) -> NDArray[np.float64]:
    return np.ascontiguousarray(a, dtype=np.float64)
