"""Learned inverse kinematics for any Robotics Toolbox robot, refined to the exact model.

`from_robot` samples a robot of roboticstoolbox-python (standard- or modified-DH
``DHRobot``, ETS or URDF ``Robot``) on a joint-angle grid and builds a PSOM in the
book's pose space (Sect. 8.2): joint angles ``q<j>`` (j the robot's joint index, from 0),
the tool position ``x y z`` (metres), the approach vector ``ax ay az`` and the normal
vector ``nx ny nz`` (third and first column of the tool frame). Joints left out of the
model stay at fixed values; the model remembers which joints it covers in its
``metadata`` (saved with it, see `layout`).

`ik` completes goal frames to joint angles with the PSOM, searching inside the robot's
joint limits, and (``refine=True``) finishes with the Levenberg-Marquardt iteration of the
toolbox's ``ETS.ik_LM`` started from the PSOM's answer: a few exact iterations instead of
the tens of a cold start, and the same pose always gives the same arm configuration.
The PSOM search and that iteration run as one call into psom's C++ core on the robot's
chain (``psom/robotics.hpp``: the same steps as ``ik_LM``, without the toolbox's per-call
overhead; a C++ program calls the same code); a chain the core does not take (joints
other than rotations about x, y or z in joint order) refines with one ``ik_LM`` call
per target. A single target is cheap: the
validated layout, the prepared searches (`psom.Mapping`) and the chain are kept per
(model, robot, bounds).
`ik_path` follows a Cartesian path, warm-starting each step's exact refinement from the
last answer in one call into the C++ core (on a redundant arm with least-norm steps); the
PSOM-only path (``refine=False``) steers a redundant arm by the book's cost-function
modulation (Sect. 6.2, 8.4).

The toolbox is the optional extra ``robotics`` (``pip install 'psom[robotics]'``).

Examples
--------
>>> import roboticstoolbox as rtb
>>> puma = rtb.models.DH.Puma560()
>>> model = from_robot(puma, 3, joints=[0, 1, 2], outputs="position")
>>> model.names
('q0', 'q1', 'q2', 'x', 'y', 'z')
>>> T = puma.fkine([0.3, 0.5, -0.4, 0.0, 0.0, 0.0])
>>> result = ik(model, puma, T)
>>> bool(result.success), bool(result.position_error < 1e-9)
(True, True)
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import threading
import weakref
from collections.abc import Callable
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

try:
    import roboticstoolbox as rtb
    from spatialmath import SE3
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError("psom.robotics needs the Robotics Toolbox for Python; install the extra: "
                      "pip install 'psom[robotics]'") from exc

from . import _validation as check
from .errors import NameMismatchError, NonFiniteError, PSOMError, ShapeError
from .kinematics import DHChain, pose_vectors
from ._manifold import PSOM
from ._mapping import Mapping
from .modulation import WeightSchedule, augment, complete_modulated, discomfort
from ._search import Completion, Status

__all__ = ["IKResult", "Layout", "dh_robot", "from_robot", "ik", "ik_path", "layout",
           "workspace"]

POSITION_NAMES = ("x", "y", "z")
#: Position, approach vector, normal vector: the pose space of Sect. 8.2.
POSE_NAMES = POSITION_NAMES + ("ax", "ay", "az", "nx", "ny", "nz")
#: The metadata key under which a model built by `from_robot` records its layout.
METADATA_KEY = "psom.robotics"
#: Tolerance of the rigid-transform check of goal frames and tools.
RIGID_TOL = 1e-6
#: Constant damping of the toolbox's refinement of a redundant arm (ik_LM's "wampler"
#: method), for a chain the C++ core does not take. The default ("chan") damping,
#: proportional to the error, vanishes near the solution, where J^T J of a redundant arm is
#: singular: ik_LM's steps then amplify rounding along the self-motion, and the solve ends in
#: NaN or a jump (measured on a 7-joint Panda at tol 1e-9). The C++ core takes the "chan"
#: step of a redundant arm in the row space instead (psom/robotics.hpp, `Damping`), which
#: stays well conditioned there and converges where constant damping crawls (near
#: singularities).
REDUNDANT_DAMPING = 1e-4
_EYE3 = np.eye(3)
_BOTTOM_ROW = np.array([0.0, 0.0, 0.0, 1.0])
#: Step tolerance (a fraction of each axis' span, ``SearchOptions.xtol``) and step budget
#: (``max_iter``) of the PSOM search that starts the exact refinement: its answer only has
#: to lie in the refinement's basin, and a PSOM step on a 3^6 pose model costs several
#: refinement steps. Measured on 1000 in-range targets each of a 3^6 Puma 560, UR5 and
#: Panda (bench_robotics): from the default 1e-4 to 0.1 the refinement's mean iterations
#: stay at 4.07-4.09 / 4.07-4.08 / 4.54-4.58 and the PSOM steps fall from 4.6 / 4.5 / 8.4
#: to 2.0 / 1.9 / 2.6; one step (``SEED_STEPS``) instead leaves 5.2 / 5.2 / 6.4 refinement
#: iterations, the same successes (100 %) and answers (99.8-100 % the same q), and takes
#: the single-target ``ik`` from 21.5 - 22.2 us to 15.3 - 16.8 us (one run, side by side);
#: over the full joint limits (plain 3^n models, 5000 targets) the mean attempts fell
#: (Puma 560 1.89 -> 1.72). Its ``seed_status`` is then NOT_CONVERGED (the budget ended the
#: search), where a larger ``xtol`` would stop it as NEAREST with a residual above the
#: manifold's tolerance and so misreport reachable targets.
SEED_XTOL = 0.1
SEED_STEPS = 1
#: Default most refinements per target of `ik` (the C++ core's DEFAULT_ATTEMPTS): the
#: warm start, the PSOM's answer, then the seeds nearest the goal's pose (the model's nodes;
#: for a `workspace`, its seed grid first), after 4 of them alternating with random restarts
#: drawn uniformly inside the limits (seeded by the goal: the same for a goal in any batch).
#: Measured over the full joint limits (5000 targets each, tol 1e-9) on a Puma 560, UR5,
#: KR5, IRB 140, 7-joint Panda and LBR, with a `workspace` and with a plain 3^n
#: `from_robot` model: success 99.86-100 % within 24 attempts, 99.96-100 % within 32; the
#: mean is 1.2 - 2.1 attempts. An out-of-reach goal takes all of them (UR5: ~0.9 ms).
ATTEMPTS = 32
#: Default refinements per target of ``ik(..., solutions="all")`` (no early stop).
ALL_ATTEMPTS = 64
#: Most solutions ``solutions="all"`` returns per target.
ALL_CAPACITY = 64
#: Radians: two solutions are distinct when some joint differs by more than this.
DISTINCT = 1e-6
#: Radians: a fallback seed closer than this in every joint to a tried one is skipped.
SEPARATION = 0.5
#: Radians: a warm start's answer that moved a joint further than this from ``q0`` jumped
#: to another branch (a control loop's consecutive goals are close), so the PSOM seeds.
WARM_JUMP = 0.5
#: Prepared calls (search, limits, refining chain) of `ik` kept, the last ones made.
PLANS_KEPT = 8
_STATUSES = tuple(sorted(Status))
_FLOAT64 = np.dtype(np.float64)
#: Search stages of each `ik_path` step and the decay of the auxiliary weights per stage.
PATH_STAGES, PATH_RATIO = 4, 1.0


# ---------------------------------------------------------------------- validation helpers
def _check_robot(robot: Any) -> None:
    if not isinstance(robot, rtb.BaseRobot):
        raise PSOMError(f"robot must be a Robotics Toolbox robot (DHRobot, ETS or URDF Robot), "
                        f"got {type(robot).__name__}")
    if not all(j == "R" for j in robot.structure):
        raise PSOMError(f"robot {robot.name!r} has joint structure {robot.structure!r}; "
                        "psom.robotics supports revolute joints only")


def _joint_indices(joints: ArrayLike | None, n: int) -> np.ndarray:
    if joints is None:
        return np.arange(n)
    arr = np.asarray(joints)
    if arr.ndim != 1 or arr.size == 0 or not np.issubdtype(arr.dtype, np.integer):
        raise ShapeError(f"joints must be a non-empty sequence of joint indices, got {joints!r}")
    if np.any((arr < 0) | (arr >= n)):
        raise ShapeError(f"joints {arr.tolist()} out of range: the robot has joints 0 .. {n - 1}")
    if np.unique(arr).size != arr.size:
        raise ShapeError(f"joints must not repeat, got {arr.tolist()}")
    return arr.astype(np.intp)


def _joint_ranges(ranges: ArrayLike | None, qlim: np.ndarray, what: str) -> np.ndarray:
    """(k, 2) working ranges, checked to lie inside the limits ``qlim`` (k, 2)."""
    if ranges is None:
        return qlim.copy()
    r = np.asarray(ranges, dtype=float)
    if r.shape != qlim.shape:
        raise ShapeError(f"{what} must have shape {qlim.shape} (one (lo, hi) per model joint), "
                         f"got {r.shape}")
    if not np.all(np.isfinite(r)):
        raise NonFiniteError(f"{what} hold NaN or infinity: {r.tolist()}")
    if np.any(r[:, 0] >= r[:, 1]):
        raise PSOMError(f"{what} need lo < hi per joint, got {r.tolist()}")
    outside = (r[:, 0] < qlim[:, 0] - 1e-12) | (r[:, 1] > qlim[:, 1] + 1e-12)
    if np.any(outside):
        i = int(np.argmax(outside))
        raise PSOMError(f"{what} row {i} = {r[i].tolist()} lies outside the joint limit "
                        f"qlim = {qlim[i].tolist()}")
    return r


def _rigid(T: Any, what: str) -> np.ndarray:
    """Goal frames as a C-contiguous (N, 4, 4) float64 array, checked to be rigid transforms."""
    if isinstance(T, SE3):
        T = T.A
    try:
        A = np.array(T, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{what} must be a (4, 4) or (N, 4, 4) array or an SE3, got "
                         f"{type(T).__name__}") from exc
    if A.ndim == 2:
        A = A[None]
    if A.ndim != 3 or A.shape[1:] != (4, 4) or A.shape[0] == 0:
        raise ShapeError(f"{what} must have shape (4, 4) or (N, 4, 4), got {np.shape(T)}")
    kernels = _compiled_module()
    if kernels is None or not kernels.rigid(A, RIGID_TOL):
        _check_rigid(A, what)   # names the first transform that fails
    return A


def _check_rigid(A: np.ndarray, what: str) -> None:
    if not np.isfinite(A).all():
        bad = int(np.argmax(~np.all(np.isfinite(A), axis=(1, 2))))
        raise NonFiniteError(f"{what} holds NaN or infinity (first in transform {bad})")
    R = A[:, :3, :3]
    gram = np.abs(np.swapaxes(R, 1, 2) @ R - _EYE3).max(axis=(1, 2))
    bottom = np.abs(A[:, 3] - _BOTTOM_ROW).max(axis=1)
    bad = (gram > RIGID_TOL) | (bottom > RIGID_TOL) | (np.linalg.det(R) < 0)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise PSOMError(f"{what}[{i}] is not a rigid transform (rotation orthonormal with det +1 "
                        f"and bottom row [0 0 0 1], to {RIGID_TOL}): |R^T R - I| = {gram[i]:.3g}, "
                        f"bottom row {A[i, 3].tolist()}")


@functools.cache
def _compiled_module() -> ModuleType | None:
    """`psom._robotics_compiled` (the C++ core's robot kernels), or None where the core is
    not built (a source tree run without installing: the toolbox and NumPy then)."""
    try:
        from . import _robotics_compiled
    except ImportError:
        return None
    return _robotics_compiled


# ---------------------------------------------------------------------- the robot's chain
_CHAINS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_LAYOUTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _chain_key(fixed: dict[int, float], tool: np.ndarray) -> tuple:
    return tuple(sorted(fixed.items())), tool.tobytes()


def _chain(robot: Any, fixed: dict[int, float], tool: np.ndarray) -> Any:
    """The robot's ETS with the ``fixed`` joints frozen and ``tool`` appended (cached).

    The toolbox builds ``robot.ets()`` in milliseconds, so every robot's chains are kept
    (weakly, they go with the robot); a robot changed after its first use keeps its old
    chain here.
    """
    key = _chain_key(fixed, tool)
    per_robot = _CHAINS.setdefault(robot, {})
    chain = per_robot.get(key)
    if chain is None:
        links, k = [], 0
        for et in robot.ets():
            if et.isjoint and et.jindex in fixed:
                links.append(rtb.ET.SE3(et.A(fixed[et.jindex])))
            elif et.isjoint:
                moving = copy.deepcopy(et)      # renumber a copy, never the robot's own ET
                moving.jindex = k
                k += 1
                links.append(moving)
            else:
                links.append(et)
        if not np.allclose(tool, np.eye(4)):
            links.append(rtb.ET.SE3(tool))
        # mypy resolves rtb.ETS to the submodule of that name; the package exports the class.
        chain = per_robot[key] = rtb.ETS(links)  # type: ignore[operator]
    return chain


def dh_robot(chain: DHChain, *, qlim: ArrayLike | None = None, name: str = "DH chain") -> Any:
    """The toolbox ``DHRobot`` of a psom `DHChain` (standard DH, its tool length included).

    Parameters
    ----------
    chain : DHChain
        E.g. ``psom.kinematics.puma560("fgl")``, the parameter set of the book's tables.
    qlim : array_like, shape (2, n), optional
        Joint limits (lower row, upper row) in radians; default [-pi, pi] per joint.
    name : str

    Examples
    --------
    >>> from psom.kinematics import puma560
    >>> arm = puma560("fgl", tool_lz=0.2)
    >>> robot = dh_robot(arm, name="Puma 560 (FGL)")
    >>> q = np.array([-1.5, -2.4, 0.3, 0.2, -0.7, 1.6])
    >>> bool(np.allclose(robot.fkine(q).A, arm.fk(q)))
    True
    """
    if not isinstance(chain, DHChain):
        raise PSOMError(f"chain must be a psom.kinematics.DHChain, got {type(chain).__name__}")
    limits = np.tile([[-np.pi], [np.pi]], chain.n) if qlim is None else np.asarray(qlim, float)
    if limits.shape != (2, chain.n) or not np.all(np.isfinite(limits)):
        raise ShapeError(f"qlim must be a finite (2, {chain.n}) array, got shape {limits.shape}")
    links = [rtb.RevoluteDH(a=a, d=d, alpha=alpha, offset=offset, qlim=limits[:, i])
             for i, (a, d, alpha, offset) in enumerate(zip(chain.a, chain.d, chain.alpha,
                                                           chain.offset))]
    return rtb.DHRobot(links, name=name, tool=SE3.Tz(chain.tool_lz))


# ---------------------------------------------------------------------- the model's layout
@dataclass(frozen=True)
class Layout:
    """What a robot PSOM covers: recorded by `from_robot` in ``model.metadata``.

    Attributes
    ----------
    robot : str
        The robot's name when the model was built.
    n : int
        The robot's number of joints.
    joints : tuple of int
        The robot joints the model varies, in the order of its parameter axes.
    fixed : dict {int: float}
        The values (radians) of the other joints.
    outputs : {"pose", "position"}
        Whether the model holds approach and normal vectors besides the position.
    tool : ndarray, shape (4, 4)
        The tool transform appended to the robot's end effector.
    """

    robot: str
    n: int
    joints: tuple[int, ...]
    fixed: dict
    outputs: str
    tool: np.ndarray

    @property
    def feature_names(self) -> tuple[str, ...]:
        return POSE_NAMES if self.outputs == "pose" else POSITION_NAMES

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f"q{j}" for j in self.joints) + self.feature_names

    def configuration(self, q_model: ArrayLike) -> np.ndarray:
        """Model joint values (..., k) to whole-robot configurations (..., n)."""
        q_model = np.asarray(q_model, dtype=float)
        full = np.empty(q_model.shape[:-1] + (self.n,))
        for j, value in self.fixed.items():
            full[..., j] = value
        full[..., list(self.joints)] = q_model
        return full

    def to_metadata(self) -> dict[str, Any]:
        return {"robot": self.robot, "n": self.n, "joints": list(self.joints),
                "fixed": {str(j): v for j, v in self.fixed.items()}, "outputs": self.outputs,
                "tool": self.tool.tolist()}


def layout(model: Any) -> Layout:
    """The `Layout` a model built by `from_robot` recorded (it survives `psom.save`/`psom.load`).

    Examples
    --------
    >>> import roboticstoolbox as rtb
    >>> model = from_robot(rtb.models.DH.UR5(), 3, joints=[0, 1, 2], outputs="position")
    >>> layout(model).joints, layout(model).fixed
    ((0, 1, 2), {3: 0.0, 4: 0.0, 5: 0.0})
    """
    meta = getattr(model, "metadata", {}).get(METADATA_KEY)
    if meta is None:
        raise PSOMError("model was not built by psom.robotics.from_robot (its metadata has no "
                        f"{METADATA_KEY!r} entry)")
    try:
        found = Layout(robot=str(meta["robot"]), n=int(meta["n"]),
                       joints=tuple(int(j) for j in meta["joints"]),
                       fixed={int(j): float(v) for j, v in meta["fixed"].items()},
                       outputs=str(meta["outputs"]), tool=np.array(meta["tool"], dtype=float))
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise PSOMError(f"model.metadata[{METADATA_KEY!r}] is malformed: {exc}") from exc
    if found.names != model.names:
        raise NameMismatchError(f"model components {model.names} do not match its recorded "
                                f"robot layout {found.names}")
    return found


# ---------------------------------------------------------------------- building
def from_robot(robot: Any, shape: int | ArrayLike, *, joints: ArrayLike | None = None,
               ranges: ArrayLike | None = None, fixed: ArrayLike | None = None,
               outputs: str = "pose", spacing: str = "chebyshev", tool: Any = None,
               manifold: str = "lattice") -> PSOM:
    """A PSOM of a robot's kinematics, sampled on a joint-angle grid (Sect. 8.2).

    Parameters
    ----------
    robot : roboticstoolbox robot
        A ``DHRobot`` (standard or modified DH), an ETS ``Robot`` or a URDF robot with
        revolute joints.
    shape : int or sequence of int
        Nodes per model joint (an int: the same on every axis).
    joints : sequence of int, optional
        Robot joint indices (from 0) the model varies, in the order of its axes; default all.
    ranges : array_like, shape (len(joints), 2), optional
        Working range (lo, hi) per model joint in radians; default the robot's ``qlim``.
        Must lie inside ``qlim``.
    fixed : array_like, shape (robot.n - len(joints),), optional
        Values of the other joints, in increasing joint order; default the robot's ``qz``
        (zeros where it has none; the mid of the limits for a joint whose ``qz`` lies
        outside them).
    outputs : {"pose", "position"}
        "pose": position, approach and normal vector (9 components, Sect. 8.2);
        "position": x, y, z only.
    spacing : {"chebyshev", "equidistant"}
        The Chebyshev zeros of T_n scaled to each range (the book's C-PSOM, more accurate)
        or border-inclusive equidistant samples.
    tool : SE3 or array_like (4, 4), optional
        A tool frame appended to the robot's end effector (its own ``tool`` is already in).
    manifold : {"lattice", "kernel"}
        "lattice": the PSOM of the grid; "kernel": a `psom.KernelPSOM` through the same
        joint samples (its kernel family and length scales chosen by leave-one-out), which
        `ik` seeds and refines exactly as it does a lattice (its own ``complete`` answers
        carry error bars, ``Completion.error``).

    Returns
    -------
    PSOM
        A `psom.PSOM` (or `psom.KernelPSOM`): components ``q<j>`` for the model joints,
        then ``x y z [ax ay az nx ny nz]``; ``model.metadata`` records the `Layout`.

    Examples
    --------
    >>> import roboticstoolbox as rtb
    >>> panda = rtb.models.ETS.Panda()
    >>> model = from_robot(panda, 2, joints=[0, 1, 2, 3, 4, 5], fixed=[0.7])
    >>> model.shape, model.names[:7]
    ((2, 2, 2, 2, 2, 2), ('q0', 'q1', 'q2', 'q3', 'q4', 'q5', 'x'))
    """
    _check_robot(robot)
    n = robot.n
    qlim = np.asarray(robot.qlim, dtype=float).T
    idx = _joint_indices(joints, n)
    work = _joint_ranges(ranges, qlim[idx], "ranges")
    others = np.setdiff1d(np.arange(n), idx)
    if fixed is None:
        qz = np.asarray(getattr(robot, "qz", np.zeros(n)), dtype=float)[others]
        lo, hi = qlim[others, 0], qlim[others, 1]
        values = np.where((qz >= lo) & (qz <= hi), qz, 0.5 * (lo + hi))
    else:
        values = np.asarray(fixed, dtype=float)
        if values.shape != others.shape:
            raise ShapeError(f"fixed must hold {others.size} values (joints "
                             f"{others.tolist()}, the ones not in the model), got shape "
                             f"{values.shape}")
        if not np.all(np.isfinite(values)):
            raise NonFiniteError(f"fixed holds NaN or infinity: {values.tolist()}")
        outside = (values < qlim[others, 0]) | (values > qlim[others, 1])
        if np.any(outside):
            j = int(others[np.argmax(outside)])
            raise PSOMError(f"fixed value {values[np.argmax(outside)]!r} of joint {j} lies "
                            f"outside its limit qlim = {qlim[j].tolist()}")
    if outputs not in ("pose", "position"):
        raise PSOMError(f"outputs must be 'pose' or 'position', got {outputs!r}")
    manifold = check.choice(manifold, "manifold", ("lattice", "kernel"))
    tool_T = np.eye(4) if tool is None else _rigid(tool, "tool")[0]
    found = Layout(robot=str(robot.name), n=n, joints=tuple(int(j) for j in idx),
                   fixed={int(j): float(v) for j, v in zip(others, values)}, outputs=outputs,
                   tool=tool_T)
    chain = _chain(robot, {}, tool_T)
    # the checked integers (2.7, "3" and True are no node counts), one for every joint
    sizes = check.lattice_shape(shape)
    if len(sizes) not in (1, idx.size):
        raise ShapeError(f"shape must be one int or {idx.size} ints (one per model joint), got "
                         f"{len(sizes)}")
    shape = sizes * idx.size if len(sizes) == 1 else sizes

    def features(q_model: np.ndarray) -> np.ndarray:
        # One compiled call for the whole grid: the toolbox evaluates the batch in C++.
        frames = chain.eval(np.ascontiguousarray(found.configuration(q_model)))
        feats = pose_vectors(frames.reshape(-1, 4, 4))
        return feats if outputs == "pose" else feats[:, :3]

    if manifold == "kernel":
        from ._kernel import KernelPSOM

        model: PSOM = KernelPSOM.from_function(features, work, shape, spacing=spacing,
                                               names=found.names)
    else:
        model = PSOM.from_function(features, work, shape, spacing=spacing, names=found.names)
    model.metadata = {METADATA_KEY: found.to_metadata()}
    return model


#: The metadata key (inside the robot layout's entry) of a `workspace` model: its seed grid.
WORKSPACE_KEY = "workspace"


def workspace(robot: Any, *, joints: ArrayLike | None = None, fixed: ArrayLike | None = None,
              tool: Any = None, shape: int | ArrayLike = 3, seeds: int = 3,
              outputs: str = "pose") -> PSOM:
    """A model of the robot's whole workspace: its full joint limits and all IK branches.

    A PSOM over the full joint limits (`from_robot` with ``ranges`` the robot's ``qlim``),
    plus a seed grid: ``seeds`` equidistant joint values per model joint (the centres of
    ``seeds`` equal cells of each limit) whose poses `ik` ranks against each goal's (the
    metric of the search) to seed its fallback and ``solutions="all"``: each IK branch's
    solutions lie in some cells, and the cells' centres nearest the goal in pose space start
    the exact refinement in their basins. The grid is recorded in the model's metadata and
    rebuilt from the robot's own kinematics when first used (a file stores the PSOM only:
    it saves and loads with `psom.save` / `psom.load` like any model).

    `ik` on a workspace refines from the grid's entries nearest the goal first and asks the
    PSOM last: over the full limits a coarse PSOM's search takes ~20 steps and its answer
    starts a successful refinement for ~73 % of the targets, the nearest entry of a 4^6 grid
    for ~88 % at a linear scan's cost (measured on a Puma 560, 300 targets, 3^6 PSOM).
    The answers' ``seed_status`` is then -1 (no search ran) unless the PSOM was reached.

    Parameters
    ----------
    robot, joints, fixed, tool, outputs
        As for `from_robot`.
    shape : int or sequence of int
        Nodes per model joint of the PSOM (over the full limits).
    seeds : int
        Seed-grid points per model joint (>= 1); seeds ** len(joints) configurations.
        Measured on a Puma 560 (200 targets over the full limits, 64 attempts): 3, 4 and 5
        per joint found 99.8, 99.9 and 99.5 % of the analytic solutions (``ikine_a``) inside
        the limits. The ranking scans the whole grid per target (~40 us for 4^6 + 3^6
        entries), so 3 (with the PSOM's 3^6 nodes, 1458 entries) is the default: success
        99.95-100 % over the full limits of a Puma 560, UR5, KR5 and IRB 140 (2000 targets
        each), 35-40 us a target in a batch.

    Examples
    --------
    >>> import roboticstoolbox as rtb
    >>> puma = rtb.models.DH.Puma560()
    >>> ws = workspace(puma)
    >>> T = puma.fkine([0.3, 0.5, -0.4, 0.2, 0.6, 0.1])
    >>> every = ik(ws, puma, T, solutions="all")
    >>> every.shape[1], bool(len(every) >= 4)
    (6, True)
    """
    if isinstance(seeds, bool) or not isinstance(seeds, (int, np.integer)) or seeds < 1:
        raise PSOMError(f"seeds must be a positive integer, got {seeds!r}")
    model = from_robot(robot, shape, joints=joints, fixed=fixed, tool=tool, outputs=outputs)
    entry = dict(model.metadata[METADATA_KEY])
    entry[WORKSPACE_KEY] = {"seeds": int(seeds)}
    model.metadata = {METADATA_KEY: entry}
    return model


def _seed_grid(model: Any, plan: _Plan) -> tuple[np.ndarray, np.ndarray] | None:
    """A workspace model's seed grid: pose components (S, f) and chain-order joint values
    (S, n), from the robot's own kinematics; None for a plain model."""
    entry = model.metadata.get(METADATA_KEY, {})
    spec = entry.get(WORKSPACE_KEY) if isinstance(entry, dict) else None
    if spec is None:
        return None
    try:
        count = int(spec["seeds"])
    except (KeyError, TypeError, ValueError) as exc:
        raise PSOMError(f"model.metadata[{METADATA_KEY!r}][{WORKSPACE_KEY!r}] is malformed: "
                        f"{exc}") from exc
    if count < 1:
        raise PSOMError(f"a workspace's seed grid needs seeds >= 1, got {count}")
    limits = plan.limits[plan.order]             # chain order
    cells = (np.arange(count) + 0.5) / count
    axes = [lo + cells * (hi - lo) for lo, hi in limits]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, limits.shape[0])
    full = np.empty((grid.shape[0], plan.template.size))
    full[:] = plan.template
    full[:, plan.columns] = grid
    frames = _chain(plan.robot, {}, plan.found.tool).eval(np.ascontiguousarray(full))
    feats = _features(plan.found, frames.reshape(-1, 4, 4))
    return np.ascontiguousarray(feats), np.ascontiguousarray(grid)


# ---------------------------------------------------------------------- solving
@dataclass
class IKResult:
    """Joint angles for goal frames, one entry per target.

    Attributes
    ----------
    q : ndarray, shape (N, robot.n) or (robot.n,)
        Whole-robot configurations (fixed joints filled in).
    success : ndarray of bool, shape (N,) or scalar
        Refined: the returned ``q`` meets ``tol`` in position (m) and, for pose models,
        orientation (rad), on the robot's exact kinematics, inside the joint limits (and
        ``bounds``). Unrefined: the PSOM's status is MATCHED (converged on the manifold,
        inside its domain).
    position_error : ndarray, shape (N,) or scalar
        |r(q) - r_goal| in metres, after the robot's own forward kinematics.
    orientation_error : ndarray, shape (N,) or scalar
        Rotation angle between attained and goal frame (radians).
    iterations : ndarray of int, shape (N,) or scalar
        PSOM search steps plus refinement iterations.
    status : ndarray of int, shape (N,), or Status
        The fate of the returned ``q`` on the exact model (refined): MATCHED exactly where
        ``success``; otherwise ``q`` is the least-error point inside the limits the attempts
        found, NEAREST where its attempt ended on a local minimum of the error above ``tol``
        or reached the goal only outside the limits (an out-of-reach goal), NOT_CONVERGED
        where an iteration limit or a non-finite step ended it. Unrefined: the PSOM's status.
    seed_status : ndarray of int, shape (N,), or Status or None
        The seeding PSOM search's own status (``psom.Status``); -1 (None for a single
        target) where a warm start ``q0`` answered without asking the PSOM.
    attempts : ndarray of int, shape (N,) or scalar
        Refinements run per target: the warm start, the PSOM's answer, then the fallback's
        seeds (see `ik`'s ``attempts``).
    completion : Completion
        The PSOM completion the answer started from (made when first read; rows of NaN
        where a warm start answered).
    """

    q: np.ndarray
    # arrays for a batch, scalars for a single target
    success: Any
    position_error: Any
    orientation_error: Any
    iterations: Any
    status: Any
    seed_status: Any
    attempts: Any
    #: the completion, or the function that makes it: a single target's answer does not
    #: wait for a Completion object that few callers read
    _completion: Completion | Callable[[], Completion] = field(repr=False, compare=False)

    @property
    def completion(self) -> Completion:
        if not isinstance(self._completion, Completion):
            self._completion = self._completion()
        return self._completion

    def single(self) -> IKResult:
        fields = {name: getattr(self, name)[0] for name in ("q", "success", "position_error",
                                                            "orientation_error", "iterations",
                                                            "attempts")}
        completion = self.completion.single()
        seed = int(self.seed_status[0])
        return IKResult(**fields, status=Status(int(self.status[0])),
                        seed_status=None if seed < 0 else Status(seed),
                        _completion=completion)

    def __len__(self) -> int:
        return int(np.shape(self.success)[0]) if np.ndim(self.success) else 1


def _frame_errors(frames: np.ndarray, goals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position distance and rotation angle between attained and goal frames, (N,) each."""
    position = np.linalg.norm(frames[:, :3, 3] - goals[:, :3, 3], axis=1)
    R = np.swapaxes(goals[:, :3, :3], 1, 2) @ frames[:, :3, :3]
    # atan2 of sine and cosine stays accurate for small angles, where arccos does not.
    skew = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]],
                    axis=1)
    angle = np.arctan2(0.5 * np.linalg.norm(skew, axis=1),
                       0.5 * (np.trace(R, axis1=1, axis2=2) - 1.0))
    return position, angle


def _prepare(model: Any, robot: Any, bounds: ArrayLike | None) -> tuple[Layout, np.ndarray]:
    """The model's layout, checked against ``robot``, and the (k, 2) search bounds.

    Both are cached (the robot's limits with its chains, the layout while the model's
    metadata entry is the same object): a single-target call should cost little more
    than its search.
    """
    if not isinstance(model, PSOM):
        raise PSOMError(f"model must be a PSOM built by from_robot, got {type(model).__name__}")
    per_robot = _CHAINS.get(robot) if isinstance(robot, rtb.BaseRobot) else None
    if per_robot is None:
        _check_robot(robot)
        per_robot = _CHAINS.setdefault(robot, {})
    qlim = per_robot.get("qlim")
    if qlim is None:
        qlim = per_robot["qlim"] = np.asarray(robot.qlim, dtype=float).T
    entry = model.metadata.get(METADATA_KEY)
    cached = _LAYOUTS.get(model)
    if cached is not None and cached[0] is entry:
        found = cached[1]
    else:
        found = layout(model)
        _LAYOUTS[model] = (entry, found)
    if qlim.shape[0] != found.n:
        raise PSOMError(f"model was built for {found.robot!r} with {found.n} joints; robot "
                        f"{robot.name!r} has {qlim.shape[0]}")
    limits = qlim[list(found.joints)]
    return found, limits if bounds is None else _joint_ranges(bounds, limits, "bounds")


#: A chain for `psom._robotics_compiled`: constant transforms, joint axis codes, signs.
_ChainTables = tuple[np.ndarray, np.ndarray, np.ndarray]


@dataclass(frozen=True)
class _Plan:
    """What `ik` prepares once per (model, robot, bounds)."""

    robot: Any
    found: Layout
    #: the metadata entry the layout was read from (the plan is stale once it changes)
    entry: Any
    #: (k, 2) limits of the model joints, in model order
    limits: np.ndarray
    #: the prepared PSOM completions of the model joints from the pose components: to
    #: the search's own tolerance (the answer as it is), and to `SEED_XTOL` (the start of
    #: the exact refinement)
    mapping: Mapping
    seeding: Mapping
    #: model axis of each chain joint (the chain numbers them in increasing robot order)
    order: np.ndarray
    #: limits of the chain joints
    lower: np.ndarray
    upper: np.ndarray
    #: a whole-robot configuration with the fixed joints set, and the robot joints the
    #: chain joints fill in
    template: np.ndarray
    columns: np.ndarray
    #: the robot joint of each model axis
    joints: np.ndarray
    #: the chain for `psom._robotics_compiled`, None for the toolbox's ik_LM
    tables: _ChainTables | None
    #: the refining arm in the C++ core (``psom._core.RobotArm``: chain, limits, error
    #: weights, damping, template and columns; None with ``tables``)
    arm: Any
    #: the query slot of each pose component and the row column of each chain joint's
    #: PSOM answer, for `psom._robotics_compiled.inverse_kinematics`
    features: np.ndarray
    rows: np.ndarray
    #: per refine flag, (the prepared completion, its ``psom._core.RobotIK``) last made:
    #: remade when the Mapping prepares anew (after the model's weights changed)
    solvers: dict = field(default_factory=dict, compare=False)
    #: the model (a weak reference: the plan cache must not keep it alive), whose nodes
    #: seed the fallback
    model: Callable[[], Any] = field(default=lambda: None, compare=False)
    #: the model axes are in chain (robot joint) order
    in_order: bool = False
    #: per refine flag, what `ik`'s single-target call needs once the plan, the prepared
    #: completion and its solver exist: (the model's weights they were made for, the
    #: ``RobotIK``, the prepared completion, the model's names, robot joints, row width)
    fast: dict = field(default_factory=dict, compare=False)

    @property
    def pose(self) -> bool:
        return self.found.outputs == "pose"

    @property
    def redundant(self) -> bool:
        return self.order.size > (6 if self.pose else 3)



_PLANS: dict[tuple, _Plan] = {}
_PLANS_LOCK = threading.Lock()


def _plan(model: Any, robot: Any, bounds: ArrayLike | None) -> _Plan:
    """The `_Plan` of a call, validated by `_prepare` when first made (cached).

    A plan refers to its model (through the `Mapping`, which holds the compiled search's
    tables) and its robot, so a cache keyed weakly by them would keep them all alive;
    the last `PLANS_KEPT` made are kept instead. While a plan is kept its model and
    robot are alive, so their ``id`` in the key is their own.
    """
    if bounds is None:
        key: tuple = (id(model), id(robot))
    else:
        b = np.asarray(bounds, dtype=float)
        key = (id(model), id(robot), b.shape, b.tobytes())
    plan = _PLANS.get(key)
    if plan is not None and model.metadata.get(METADATA_KEY) is plan.entry:
        return plan
    found, limits = _prepare(model, robot, bounds)
    order = np.argsort(found.joints)
    inputs, outputs = list(found.feature_names), list(model.names[:len(found.joints)])
    lower = np.ascontiguousarray(limits[order, 0])
    upper = np.ascontiguousarray(limits[order, 1])
    template = found.configuration(np.full(order.size, np.nan))
    columns = np.sort(found.joints)
    tables = _compiled_chain(robot, found)
    searched = np.array([model.component_index(n) for n in inputs])
    # the prepared completion's queries hold the inputs in increasing component order
    features = np.argsort(np.argsort(searched))
    rows = np.array([model.component_index(outputs[v]) for v in order])
    plan = _Plan(robot, found, model.metadata.get(METADATA_KEY), limits,
                 model.mapping(inputs, outputs, bounds=limits),
                 model.mapping(inputs, outputs, bounds=limits, xtol=SEED_XTOL,
                               max_iter=SEED_STEPS),
                 order, lower, upper, template, columns, np.array(found.joints), tables, None,
                 features, rows, model=weakref.ref(model),
                 in_order=bool(np.array_equal(order, np.arange(order.size))))
    if tables is not None:
        kernels = _compiled_module()
        assert kernels is not None
        # "chan" damping with ik_LM's default k = 1 (row space on a redundant arm)
        arm = kernels.arm(kernels.chain(tables), lower, upper, _MASKS[plan.pose], 1.0, True,
                          template, columns)
        plan = dataclasses.replace(plan, arm=arm)
    with _PLANS_LOCK:
        _PLANS.pop(key, None)
        _PLANS[key] = plan
        while len(_PLANS) > PLANS_KEPT:
            del _PLANS[next(iter(_PLANS))]
    return plan


def _features(found: Layout, goals: np.ndarray) -> np.ndarray:
    """The model's pose components of goal frames (N, 4, 4): (N, 9) or (N, 3)."""
    feats = pose_vectors(goals)
    return feats if found.outputs == "pose" else feats[:, :3]


def _queries(model: PSOM, found: Layout, goals: np.ndarray) -> np.ndarray:
    X = np.full((goals.shape[0], model.d), np.nan)
    X[:, len(found.joints):] = _features(found, goals)
    return X


def ik(model: PSOM, robot: Any, T: Any, *, refine: bool = True, tol: float = 1e-9,
       max_iter: int = 100, bounds: ArrayLike | None = None, q0: ArrayLike | None = None,
       attempts: int | None = None, solutions: str = "best") -> Any:
    """Inverse kinematics: joint angles that put the tool at the goal frames ``T``.

    Parameters
    ----------
    model : PSOM
        Built by `from_robot` for this robot (or loaded from its file).
    robot : roboticstoolbox robot
        The robot whose exact kinematics refine the answer and measure its errors.
    T : array_like, shape (4, 4) or (N, 4, 4), or SE3
        Goal tool frames (rigid transforms, checked to 1e-6).
    refine : bool
        True: finish with the exact Levenberg-Marquardt iteration of the toolbox's
        ``ETS.ik_LM`` (run by psom's C++ core) from the PSOM's answer, rejecting answers
        outside the joint limits; where that fails, from further seeds (``attempts``).
        The PSOM search then takes one step (`SEED_STEPS`) from its best node, enough to
        start the exact iteration in its basin; ``seed_status`` and ``completion`` are that
        search's (NOT_CONVERGED where the step budget ended it), ``status`` the returned
        answer's fate.
        False: the PSOM's answer as it is, searched to the default tolerance.
    tol : float
        Success of a refined answer: position error (m) and, for pose models, orientation
        error (rad) at most ``tol``. (The toolbox's ``ik_LM`` ``tol`` bounds the squared
        error E = 1/2 |e|^2 instead, e the 6-vector of position and angle-axis errors: its
        1e-6 admits |e| up to 1.4e-3. psom stops at E < tol^2 / 8, |e| <= tol / 2, and then
        checks the errors on the robot's own kinematics.)
    max_iter : int
        Iteration limit of each refinement.
    bounds : array_like, shape (len(joints), 2), optional
        Limits of the model joints for the answer (and the fallback's seeds); default and
        outermost the robot's ``qlim``. With the C++ core a new ``bounds`` costs nothing
        extra (the PSOM's search keeps the robot's limits, its answer is clipped into them).
    q0 : array_like, shape (robot.n,) or (N, robot.n), optional
        Warm start (a control loop's previous answer), whole-robot configuration(s): the
        refinement from q0 comes first and answers if it succeeds without moving any model
        joint further than `WARM_JUMP` (a jump to another branch); the PSOM seeds otherwise
        (a jumped success is kept if no attempt nearer q0 succeeds). Needs the C++ core.
    attempts : int
        Most refinements per target (>= 1; `ATTEMPTS` by default): the warm start, the
        PSOM's answer, then the model's nodes nearest the goal's pose components (the
        metric of the search), after four of them alternating with random restarts inside
        the limits (drawn from a generator seeded by the goal's bits), each at least
        `SEPARATION` radians from every seed tried in some joint. The first success ends
        them; ``attempts`` in the result counts them.
        Needs the C++ core (without it: one refinement from the PSOM's answer). Default
        `ATTEMPTS`, with ``solutions="all"`` `ALL_ATTEMPTS`.
    solutions : {"best", "all"}
        "best": an `IKResult` (the first solution found, on q0's branch with ``q0``). "all":
        every distinct solution inside the limits (and ``bounds``) that ``attempts``
        refinements find (no early stop; best with a `workspace` model, whose seed grid
        covers every branch), as an array (S, robot.n) sorted by distance to ``q0`` (else
        in the order found), or a list of them for a batch. A refinement's answer outside
        the limits moves into them by the fewest whole turns, so for a joint
        whose limits span more than a turn (the UR5's +-2 pi) the other turns of one
        solution are not listed separately. Needs the C++ core.

    Returns
    -------
    IKResult
        Single-target fields for a single (4, 4) or one-element SE3 ``T``.

    Examples
    --------
    >>> import roboticstoolbox as rtb
    >>> ur5 = rtb.models.DH.UR5()
    >>> ranges = np.radians([[-45, 45], [-135, -45], [45, 135]])
    >>> model = from_robot(ur5, 4, joints=[0, 1, 2], ranges=ranges, outputs="position")
    >>> T = ur5.fkine([0.2, -1.0, 1.2, 0.0, 0.0, 0.0])
    >>> plain, exact = ik(model, ur5, T, refine=False), ik(model, ur5, T)
    >>> bool(plain.position_error < 0.01), bool(exact.position_error < 1e-9)
    (True, True)
    """
    # The control loop's call, one (4, 4) float64 goal to a model and robot seen before:
    # the plan, prepared completion and solver of the last such call, valid while the
    # model's weights and layout are those they were made for, and one compiled call,
    # which checks the goal, q0 and bounds. Anything it refuses, and every other call,
    # takes the full path below (which names the problem).
    if type(T) is np.ndarray and T.dtype is _FLOAT64 and T.shape == (4, 4) \
            and (refine is True or refine is False) and solutions == "best":
        kept = _PLANS.get((id(model), id(robot)))
        fast = None if kept is None else kept.fast.get(refine)
        if kept is not None and fast is not None and fast[0] is model.weights \
                and model.metadata.get(METADATA_KEY) is kept.entry \
                and type(max_iter) is int and max_iter >= 1 and 0.0 < tol < math.inf \
                and (attempts is None or (type(attempts) is int and attempts >= 1)) \
                and (q0 is None or (type(q0) is np.ndarray and q0.dtype is _FLOAT64
                                    and q0.shape == (fast[4],))) \
                and _compiled_module() is not None:
            _, solver, prepared, names, n, width = fast
            limits = None if bounds is None else _call_bounds(kept, bounds)
            out = np.empty((1, width))
            try:
                answer = solver.run_one(T, RIGID_TOL, _residual_tol(tol),
                                        max_iter if refine else 0, tol, out,
                                        None if q0 is None else q0.reshape(1, n), limits,
                                        ATTEMPTS if attempts is None else attempts,
                                        SEPARATION, WARM_JUMP)
            except ValueError:
                answer = None
            if answer is not None:
                return _single_result(out, prepared, n, refine, answer, names)
    refine = check.boolean(refine, "refine")
    plan = _plan(model, robot, None)
    if not (type(max_iter) is int and max_iter >= 1 and 0.0 < tol < math.inf):
        _check_solver_options(tol, max_iter)  # the uncommon cases, checked in full
    if solutions not in ("best", "all"):
        raise PSOMError(f"solutions must be 'best' or 'all', got {solutions!r}")
    if attempts is None:
        attempts = ATTEMPTS if solutions == "best" else ALL_ATTEMPTS
    if type(attempts) is not int or attempts < 1:
        raise PSOMError(f"attempts must be a positive integer, got {attempts!r}")
    if solutions == "all":
        return _ik_all(plan, T, tol, max_iter, bounds, q0, attempts)
    steps = max_iter if refine else 0
    mapping = plan.seeding if refine else plan.mapping
    # (read before preparing: if they change meanwhile, the fast path just misses)
    weights = model.weights
    prepared, metric = mapping.prepared()
    kernels = _compiled_module()
    if prepared is None or plan.arm is None or kernels is None:
        if q0 is not None:
            raise PSOMError("q0 (a warm start) needs psom's C++ core and a chain it takes "
                            "(revolute joints about x, y or z)")
        if bounds is not None:
            plan = _plan(model, robot, bounds)
            mapping = plan.seeding if refine else plan.mapping
        return _ik_separately(plan, mapping, T, refine, tol, steps)
    limits = None if bounds is None else _call_bounds(plan, bounds)
    # A control loop's (4, 4) float64 array goes to the compiled call as it is, which
    # checks it; any other input is converted and checked here.
    if type(T) is np.ndarray and T.dtype is _FLOAT64 and T.shape[-2:] == (4, 4) \
            and T.ndim in (2, 3) and T.size:
        single = T.ndim == 2
        goals = np.ascontiguousarray(T)   # (4, 4) or (N, 4, 4): the core takes either
    else:
        single = len(T) == 1 if isinstance(T, SE3) else np.ndim(T) == 2
        goals = _rigid(T, "T")
    count = 1 if goals.ndim == 2 else goals.shape[0]
    n = plan.template.size
    if q0 is None:
        warm = None
    elif type(q0) is np.ndarray and q0.dtype is _FLOAT64 and q0.shape == (n,) and count == 1:
        warm = q0.reshape(1, n)     # the control loop's case: the core checks it is finite
    else:
        warm = _warm_start(q0, count, n)
    out = np.empty((count, prepared.width + n + _TAIL))
    solver = _solver(kernels, plan, prepared, metric, refine)
    if single:  # the control loop's case: one call, its scalars in one tuple
        plan.fast[refine] = (weights, solver, prepared, mapping.model.names, n, out.shape[1])
        try:
            answer = solver.run_one(goals.reshape(4, 4), RIGID_TOL, _residual_tol(tol), steps,
                                    tol, out, warm, limits, attempts, SEPARATION, WARM_JUMP)
        except ValueError:
            if q0 is not None:
                _warm_start(q0, count, n)   # raises the typed error of a bad q0
            if bounds is not None:
                _refused_bounds(plan, bounds)
            raise
        if answer is None:
            _rigid(T, "T")  # raises, naming the failing transform
            raise AssertionError("a goal frame the compiled check refused passed _rigid")
        return _single_result(out, prepared, n, refine, answer, mapping.model.names)
    try:
        bad = solver.run(goals, RIGID_TOL, _residual_tol(tol), steps, tol, out,
                         mapping.workers_for(count), warm, limits, attempts, SEPARATION,
                         WARM_JUMP)
    except ValueError:
        if bounds is not None:
            _refused_bounds(plan, bounds)
        raise
    if bad >= 0:
        _rigid(T, "T")  # raises, naming the failing transform
        raise AssertionError("a goal frame the compiled check refused passed _rigid")
    return _result(out, prepared, n, refine, False, mapping.model.names)


def _ik_all(plan: _Plan, T: Any, tol: float, max_iter: int, bounds: ArrayLike | None,
           q0: ArrayLike | None, attempts: int) -> Any:
    """`ik`'s ``solutions="all"``: one call into the core (``RobotIK.run_all``)."""
    kernels = _compiled_module()
    prepared, metric = plan.seeding.prepared()
    if prepared is None or plan.arm is None or kernels is None:
        raise PSOMError('solutions="all" needs psom\'s C++ core and a chain it takes '
                        "(revolute joints about x, y or z)")
    single = len(T) == 1 if isinstance(T, SE3) else np.ndim(T) == 2
    goals = _rigid(T, "T")
    count, n = goals.shape[0], plan.template.size
    warm = None if q0 is None else _warm_start(q0, count, n)
    limits = None if bounds is None else _call_bounds(plan, bounds)
    found = np.empty((count, ALL_CAPACITY, n))
    counts = np.empty(count, dtype=np.int64)
    solver = _solver(kernels, plan, prepared, metric, True)
    try:
        solver.run_all(goals, RIGID_TOL, _residual_tol(tol), max_iter, tol, found, counts,
                       DISTINCT, plan.seeding.workers_for(count), warm, limits, attempts,
                       SEPARATION)
    except ValueError:
        if bounds is not None:
            _refused_bounds(plan, bounds)
        raise
    if single:
        return found[0, :counts[0]].copy()
    return [found[b, :counts[b]].copy() for b in range(count)]


#: Doubles after the whole-robot answer in a ``RobotIK`` row (see RobotIK.row_width).
_TAIL = 8


def _call_bounds(plan: _Plan, bounds: ArrayLike) -> np.ndarray:
    """``bounds`` (k, 2) in model order as the core takes them: (n, 2) in chain order. The
    core checks them (finite, lo < hi, inside the limits) in the call itself, so a control
    loop that changes its bounds per call pays no NumPy checks here; a refused one is
    named by `_joint_ranges` (see `_refused_bounds`)."""
    b = bounds if type(bounds) is np.ndarray and bounds.dtype is _FLOAT64 \
        else np.asarray(bounds, dtype=float)
    if b.shape != plan.limits.shape:
        _joint_ranges(b, plan.limits, "bounds")     # raises the ShapeError
    return b if plan.in_order else b[plan.order]


def _refused_bounds(plan: _Plan, bounds: ArrayLike) -> None:
    """Raise the typed error of bounds the core refused."""
    _joint_ranges(np.asarray(bounds, dtype=float), plan.limits, "bounds")
    raise AssertionError("bounds the core refused passed _joint_ranges")


def _warm_start(q0: ArrayLike, count: int, n: int) -> np.ndarray:
    """``q0`` as the core's (count, n) C-contiguous float64 warm starts, checked."""
    q = np.asarray(q0, dtype=float)
    if q.ndim == 1:
        q = q[None]
    if q.shape != (count, n):
        raise ShapeError(f"q0 must have shape ({n},) or ({count}, {n}) (whole-robot "
                         f"configurations, one per target), got {np.shape(q0)}")
    if not np.isfinite(q).all():
        raise NonFiniteError("q0 holds NaN or infinity")
    return np.ascontiguousarray(q)


def _ik_separately(plan: _Plan, mapping: Mapping, T: Any, refine: bool, tol: float,
                   steps: int) -> IKResult:
    """`ik` as a PSOM completion, then the refinement: without the C++ core, for a chain
    the core's refinement does not take, or for a model without a prepared completion
    (a LocalPSOM, which runs its own search).
    One refinement per target (no fallback); a failure is NOT_CONVERGED."""
    single = len(T) == 1 if isinstance(T, SE3) else np.ndim(T) == 2
    goals = _rigid(T, "T")
    _, completion = mapping(_features(plan.found, goals), full_output=True)
    # C-contiguous rows: ik_LM misreads strided q0 views
    start = np.ascontiguousarray(completion.x[:, plan.order])
    q, success, evaluations, position, angle = _solve(plan, goals, start, tol, steps)
    seed = np.asarray(completion.status, dtype=np.int8)
    if refine:
        status = np.where(success, Status.MATCHED, Status.NOT_CONVERGED).astype(np.int8)
    else:
        success, status = seed == Status.MATCHED, seed
    result = IKResult(q, success, position, angle, completion.iterations + evaluations,
                      status, seed, np.ones(len(goals), dtype=np.intp), completion)
    return result.single() if single else result


def _single_result(out: np.ndarray, prepared: Any, n: int, refine: bool,
                   answer: tuple[float, float, bool, int, int, int, int],
                   names: tuple[str, ...] | None) -> IKResult:
    """The single-target IKResult of ``RobotIK.run_one``'s row ``out`` and scalars."""
    W = prepared.width
    position, angle, solved, iterations, fate, seed, attempts = answer
    seed_state = None if seed < 0 else _STATUSES[seed]
    state: Status | None
    if refine:
        state, success = _STATUSES[fate], solved
    else:
        state, success = seed_state, seed_state == Status.MATCHED
    return IKResult(out[0, W:W + n], np.bool_(success), np.float64(position),
                    np.float64(angle), iterations, state, seed_state, attempts,
                    functools.partial(_completion_of, prepared, out, W, True, names))


def _result(out: np.ndarray, prepared: Any, n: int, refine: bool, single: bool,
            names: tuple[str, ...] | None) -> IKResult:
    """The IKResult of the rows ``out`` of ``RobotIK.run`` (robot of n joints); ``names``:
    the model's component names, for its Completion."""
    W = prepared.width
    made = functools.partial(_completion_of, prepared, out, W, single, names)
    tail = out[:, W + n:]
    seed = tail[:, 6].astype(np.int8)
    if refine:
        status, success = tail[:, 4].astype(np.int8), tail[:, 2] != 0.0
    else:
        status, success = seed, seed == Status.MATCHED
    return IKResult(np.ascontiguousarray(out[:, W:W + n]), success, tail[:, 0].copy(),
                    tail[:, 1].copy(), tail[:, 7].astype(np.intp) + tail[:, 3].astype(np.intp),
                    status, seed, tail[:, 5].astype(np.intp), made)


def _completion_of(prepared: Any, out: np.ndarray, W: int, single: bool,
                   names: tuple[str, ...] | None) -> Completion:
    """The Completion of the completion rows in ``out`` (made only when read), named after
    the model's components."""
    completion: Completion = prepared.completion(out[:, :W], single)
    completion.names = names
    return completion


def _solver(kernels: ModuleType, plan: _Plan, prepared: Any, metric: np.ndarray,
            refine: bool) -> Any:
    """The C++ core's completion and refinement (``psom._core.RobotIK``) of the plan for
    ``prepared``, with the model's nodes as the fallback's seeds: made once per prepared
    completion (anew after the model's weights changed)."""
    cached = plan.solvers.get(refine)
    if cached is None or cached[0] is not prepared:
        solver = kernels.inverse_kinematics(prepared, metric, plan.arm, plan.features,
                                            plan.rows)
        model = plan.model()
        if refine and model is not None:
            W = np.asarray(model.weights, dtype=float).reshape(-1, model.d)
            feats = [model.component_index(c) for c in plan.found.feature_names]
            joints = [model.component_index(f"q{j}") for j in plan.joints[plan.order]]
            seed_f, seed_q = W[:, feats], W[:, joints]
            grid = _seed_grid(model, plan)
            if grid is not None:        # a workspace: its grid, then the PSOM's nodes
                seed_f = np.concatenate([grid[0], seed_f])
                seed_q = np.concatenate([grid[1], seed_q])
            # a workspace's grid is tried before its PSOM (see `workspace`)
            solver.seeds(np.ascontiguousarray(seed_f), np.ascontiguousarray(seed_q),
                         grid is not None)
        cached = (prepared, solver)
        plan.solvers[refine] = cached
    return cached[1]


def _check_solver_options(tol: float, max_iter: int) -> None:
    if not (math.isfinite(tol) and tol > 0):
        raise PSOMError(f"tol must be a positive finite number, got {tol!r}")
    if isinstance(max_iter, bool) or int(max_iter) != max_iter or max_iter < 1:
        raise PSOMError(f"max_iter must be a positive integer, got {max_iter!r}")


def _residual_tol(tol: float) -> float:
    """The refinement's stopping threshold on E = 1/2 |e|^2 for errors within ``tol``.

    ik_LM stops when E < its tol, e the 6-vector of position and rotation errors; aiming
    at |e| <= tol / 2 leaves room for rounding in the check after it."""
    return 0.125 * tol * tol


def _solve(plan: _Plan, goals: np.ndarray, start: np.ndarray, tol: float,
           max_iter: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Exact Levenberg-Marquardt towards ``goals`` from the PSOM answers ``start`` (N, k,
    C-contiguous, in chain order) clipped to the limits.

    Returns whole-robot configurations (N, robot.n) (refined where the solve met its
    residual inside the limits, else the clipped start), success (that, and the answer's
    errors within ``tol``), the iterations, and the answers' position and rotation errors
    on the robot's own kinematics. ``max_iter`` 0: no refinement (no success), errors only.
    One call into the C++ core does it all; for a chain it does not take, one toolbox
    ``ik_LM`` per target (bench_robotics measures both).
    """
    residual_tol = _residual_tol(tol)
    kernels = _compiled_module()
    if plan.arm is None or kernels is None:
        start = np.minimum(np.maximum(start, plan.lower), plan.upper)
        q_chain, success, steps = _refine_toolbox(plan, goals, start, residual_tol, max_iter)
        found = plan.found
        frames = _chain(plan.robot, found.fixed, found.tool).eval(q_chain).reshape(-1, 4, 4)
        position, angle = _frame_errors(frames, goals)
        success &= position <= tol
        if plan.pose:
            success &= angle <= tol
        q = np.empty((q_chain.shape[0], plan.template.size))
        q[:] = plan.template
        q[:, plan.columns] = q_chain
        return q, success, steps, position, angle
    n = start.shape[0]
    q = np.empty((n, plan.template.size))
    success = np.empty(n, dtype=np.bool_)
    steps = np.empty(n, dtype=np.int64)
    position, angle = np.empty(n), np.empty(n)
    plan.arm.solve(goals, np.ascontiguousarray(start, dtype=np.float64), residual_tol,
                   max_iter, tol, q, success, steps, position, angle)
    return q, success, steps, position, angle


#: Weights of the 6-vector of position and rotation errors: pose models fix both,
#: position models the position only.
_MASKS = {True: np.ones(6), False: np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])}


def _compiled_chain(robot: Any, found: Layout) -> _ChainTables | None:
    """The refining chain as `psom._robotics_compiled` reads it (cached), or None
    without the C++ core or for a chain that is not a sequence of constant transforms and
    revolute joints about x, y or z in joint order.

    (C_0 .. C_n, axis codes, signs): T(q) = C_0 R_0(s_0 q_0) C_1 ... C_n. A joint's
    offset goes into the constant before it (rotations about one axis commute). The
    tables are checked once against the toolbox's own forward kinematics.
    """
    chain = _chain(robot, found.fixed, found.tool)
    kernels = _compiled_module()
    if kernels is None:
        # not cached: the answer is the process's, not the robot's (a None kept here would
        # outlive a test that hides the core and refuse the robot's warm starts after it)
        return None
    per_robot = _CHAINS[robot]
    key = ("compiled",) + _chain_key(found.fixed, found.tool)
    if key in per_robot:
        return per_robot[key]
    consts: list[np.ndarray] = [np.eye(4)]
    axes: list[int] = []
    signs: list[float] = []
    tables: _ChainTables | None = None
    for et in chain:
        if not et.isjoint:
            consts[-1] = consts[-1] @ et.A()
        elif et.kind in ("Rx", "Ry", "Rz") and et.jindex == len(axes):
            consts[-1] = consts[-1] @ et.A(0.0)
            axes.append("xyz".index(et.kind[1]))
            signs.append(-1.0 if et.isflip else 1.0)
            consts.append(np.eye(4))
        else:
            break
    else:
        tables = (np.ascontiguousarray(consts), np.array(axes, dtype=np.int64), np.array(signs))
        q = np.random.default_rng(0).uniform(-np.pi, np.pi, (4, len(axes)))
        position, angle = kernels.frame_errors(tables, chain.eval(q).reshape(-1, 4, 4), q)
        if max(position.max(), angle.max()) > 1e-9:
            tables = None
    per_robot[key] = tables
    return tables


def _refine_toolbox(plan: _Plan, goals: np.ndarray, start: np.ndarray, residual_tol: float,
                    max_iter: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`_solve`'s refinement with the toolbox's ``ik_LM``, one call per target."""
    n = start.shape[0]
    solved = np.zeros(n, dtype=bool)
    steps = np.zeros(n, dtype=np.intp)
    if max_iter == 0:
        return start, solved, steps
    chain = _chain(plan.robot, plan.found.fixed, plan.found.tool)
    mask = None if plan.pose else _MASKS[False]
    damping = {"method": "wampler", "k": REDUNDANT_DAMPING} if plan.redundant else {}
    out = np.empty_like(start)
    for i in range(n):
        # Rows of a C-contiguous array: ik_LM misreads strided q0 views.
        sol = chain.ik_LM(goals[i], q0=start[i], ilimit=int(max_iter), slimit=1,
                          tol=residual_tol, mask=mask, joint_limits=True, **damping)
        out[i], solved[i], steps[i] = sol.q, sol.success, sol.iterations
    solved &= np.all((out >= plan.lower) & (out <= plan.upper), axis=1)
    return np.where(solved[:, None], out, start), solved, steps


# ---------------------------------------------------------------------- redundancy
def ik_path(model: PSOM, robot: Any, path: Any, *, comfort: float = 0.005, lazy: float = 1.0,
            q_start: ArrayLike | None = None, refine: bool = True, tol: float = 1e-9,
            max_iter: int = 100, bounds: ArrayLike | None = None) -> IKResult:
    """Follow a Cartesian path with one consistent arm configuration (Sect. 6.2, 8.4).

    Refined (``refine=True``, with the C++ core), the path runs in one call into the core:
    each step is `ik` warm-started (``q0``) from the last exact answer (the first from
    ``q_start`` or the PSOM), the PSOM asked only where that fails or jumps branch, with
    `ik`'s fate rules. That keeps the branch of a 6-joint arm; on a redundant arm (more
    model joints than the goal constrains) the refinement's row-space step is the least-norm
    one, so each step moves the joints as little as the goal allows (the "lazy robot" of
    Sect. 8.4) and joints reaching a limit are held there while the others make up for it.
    Measured on 500-step circles: 1.9 - 2.4 us per step on a UR5, Puma 560 and 7-joint
    Panda (3^n pose models), where the modulated search below took ~2 - 3 ms per step.

    Unrefined, each step is the PSOM's search with the cost modulated (Sect. 6.2): for a
    redundant arm the solutions of one pose form a continuous family, along which the
    PSOM's approximate cost is almost flat, so a plain search slides far along it. Two
    auxiliary goals, whose weights decay over the search stages, steer it: the "lazy robot"
    (the joint angles of the previous step, weight ``lazy`` times their Eq. 8.3 weight) and
    the "comfortable configuration" (the book's discomfort terms
    c_j = (2 (q_j - mid_j) / (hi_j - lo_j))^2 with target 0, weight ``comfort`` relative to
    the pose components); each step starts where the previous one ended. (Without the core,
    refined: the same, the last stage replaced by the exact solve.)

    Parameters
    ----------
    model, robot, refine, tol, max_iter, bounds
        As for `ik`.
    path : array_like, shape (N, 4, 4), or SE3
        Goal frames along the path, in order.
    comfort : float
        Initial weight of each discomfort term relative to the largest Eq. 8.3 weight of a
        pose component (the book used 0.5 %); the modulated search only.
    lazy : float
        Initial weight of the previous joint angles relative to their Eq. 8.3 weights; the
        modulated search only.
    q_start : array_like, shape (len(joints),), optional
        Model-joint angles of the arm before the path; default the PSOM's answer for the
        first frame.

    Returns
    -------
    IKResult
        One entry per path frame.
    """
    refine = check.boolean(refine, "refine")
    goals = _rigid(path, "path")
    _check_solver_options(tol, max_iter)
    for name, value in (("comfort", comfort), ("lazy", lazy)):
        if not (np.isfinite(value) and value >= 0):
            raise PSOMError(f"{name} must be a finite number >= 0, got {value!r}")
    fast = _follow(model, robot, goals, q_start, refine, tol, max_iter, bounds)
    if fast is not None:
        return fast
    plan = _plan(model, robot, bounds)
    found, limits = plan.found, plan.limits
    k = len(found.joints)
    comfy = augment(model, {f"c{j}": _discomfort_of(v, limits[v]) for v, j in
                            enumerate(found.joints)})
    X = np.concatenate([_queries(model, found, goals), np.zeros((goals.shape[0], k))], axis=1)
    aux = np.zeros(comfy.d)
    aux[:k] = lazy * model.metric_weights[:k]
    aux[model.d:] = comfort * np.max(model.metric_weights[k:])
    schedule = WeightSchedule.geometric(PATH_STAGES, PATH_RATIO)
    if q_start is None:
        s = model.complete(X[0, :model.d], bounds=limits).s
    else:
        s = np.asarray(q_start, dtype=float)
        if s.shape != (k,):
            raise ShapeError(f"q_start must have shape ({k},), got {s.shape}")
        if not np.all(np.isfinite(s)):
            raise NonFiniteError(f"q_start holds NaN or infinity: {s.tolist()}")
    completions, answers = [], []
    solved = np.zeros(goals.shape[0], dtype=bool)
    iterations = np.zeros(goals.shape[0], dtype=np.intp)
    position, angle = np.empty(goals.shape[0]), np.empty(goals.shape[0])
    for i, x in enumerate(X):   # a path is sequential: each step starts where the last ended
        x = x.copy()
        x[:k] = s
        step, stages = complete_modulated(comfy, x[None], auxiliary=aux, s0=s[None],
                                          schedule=schedule, bounds=limits, return_path=True)
        iterations[i] = step.iterations[0]
        # The exact solve replaces the PSOM's aux-free last stage, which slides along
        # the flat valley of the approximate cost.
        q, good, steps, position[i:i + 1], angle[i:i + 1] = _solve(
            plan, goals[i:i + 1], stages[-2 if refine else -1, 0][plan.order][None], tol,
            max_iter if refine else 0)
        solved[i], iterations[i] = good[0], iterations[i] + steps[0]
        # A step the exact solve missed does not become the next start: its PSOM answer
        # is off by the approximation error, so the path continues from the last exact one.
        if not refine or solved[i]:
            s = q[0, plan.joints]
        completions.append(step)
        answers.append(q[0])
    completion = Completion.concatenate(completions)
    seed = np.asarray(completion.status, dtype=np.int8)
    if refine:
        success = solved
        status = np.where(solved, Status.MATCHED, Status.NOT_CONVERGED).astype(np.int8)
    else:
        success, status = seed == Status.MATCHED, seed
    return IKResult(np.array(answers), success, position, angle, iterations, status, seed,
                    np.ones(goals.shape[0], dtype=np.intp), completion)


def _follow(model: PSOM, robot: Any, goals: np.ndarray, q_start: ArrayLike | None,
            refine: bool, tol: float, max_iter: int, bounds: ArrayLike | None) -> IKResult | None:
    """`ik_path` refined, in one call into the C++ core (``RobotIK.follow``): each step
    warm-started from the last exact answer (`ik`'s ``q0``), the PSOM asked only where that
    fails or jumps branch. None where that does not apply (no refinement, no core, a chain
    the core does not take): the modulated search then.

    An arm whose joints the goal fixes has a finite set of solutions per pose, so the
    comfort term cannot move a refined answer; the lazy term's aim, the branch of the last
    step, is what the warm start keeps. On a redundant arm the warm refinement's least-norm
    steps keep the joints' motion least."""
    plan = _plan(model, robot, None)
    kernels = _compiled_module()
    if not refine or plan.arm is None or kernels is None:
        return None
    prepared, metric = plan.seeding.prepared()
    if prepared is None:
        return None
    n = plan.template.size
    start = None
    if q_start is not None:
        s = np.asarray(q_start, dtype=float)
        k = plan.order.size
        if s.shape != (k,):
            raise ShapeError(f"q_start must have shape ({k},), got {s.shape}")
        if not np.all(np.isfinite(s)):
            raise NonFiniteError(f"q_start holds NaN or infinity: {s.tolist()}")
        start = plan.template.copy()[None]
        start[0, plan.joints] = s
    limits = None if bounds is None else _call_bounds(plan, bounds)
    out = np.empty((goals.shape[0], prepared.width + n + _TAIL))
    solver = _solver(kernels, plan, prepared, metric, True)
    try:
        solver.follow(goals, RIGID_TOL, _residual_tol(tol), max_iter, tol, out, start, limits,
                      ATTEMPTS, SEPARATION, WARM_JUMP)
    except ValueError:
        if bounds is not None:
            _refused_bounds(plan, bounds)
        raise
    return _result(out, prepared, n, True, False, model.names)


def _discomfort_of(axis: int, limit: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """The discomfort of model axis ``axis`` over the training vectors (Fig. 8.9)."""
    return lambda w: discomfort(w[:, axis], limit[0], limit[1])
