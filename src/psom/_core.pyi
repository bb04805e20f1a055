"""
psom's compiled core: evaluation, Levenberg-Marquardt completion, robot chains
"""

from typing import Annotated

import numpy
from numpy.typing import NDArray


abi: int = 1

rules: dict = ...

class PreparedCompletion:
    def __init__(self, arg0: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], arg1: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], arg2: Annotated[NDArray[numpy.float64], dict(shape=(None, None, None), order='C', device='cpu', writable=False)], arg3: Annotated[NDArray[numpy.float64], dict(shape=(None, None, None), order='C', device='cpu', writable=False)], arg4: Annotated[NDArray[numpy.int64], dict(shape=(None,), order='C', device='cpu', writable=False)], arg5: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], arg6: int, arg7: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], arg8: bool, arg9: int, arg10: Annotated[NDArray[numpy.int64], dict(shape=(None,), order='C', device='cpu', writable=False)], arg11: Annotated[NDArray[numpy.int64], dict(shape=(None,), order='C', device='cpu', writable=False)], arg12: Annotated[NDArray[numpy.int64], dict(shape=(None,), order='C', device='cpu', writable=False)], arg13: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], arg14: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], arg15: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], arg16: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], arg17: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], arg18: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], arg19: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], arg20: int, arg21: float, arg22: float, arg23: float, arg24: float, arg25: bool, arg26: bool, /) -> None: ...

    def tabulate_starts(self) -> None:
        """
        Tabulate w and the Jacobian at every default start (psom::PreparedCompletion).
        """

    @property
    def has_start_table(self) -> bool: ...

    @property
    def width(self) -> int: ...

    @property
    def m(self) -> int: ...

    @property
    def k(self) -> int: ...

    @property
    def d(self) -> int: ...

    def run(self, x: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], p: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], out: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu')], workers: int = 1) -> None:
        """
        Complete the queries x (B, k) with metric p (B, k) or (1, k) into out (B, width), over `workers` threads with the GIL released.
        """

class MappingRunner:
    def __init__(self, prepared: object, p: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], order: Annotated[NDArray[numpy.int64], dict(shape=(None,), order='C', device='cpu', writable=False)], columns: Annotated[NDArray[numpy.int64], dict(shape=(None,), order='C', device='cpu', writable=False)], workers: int = 1, parallel_from: int = 1, query_width: int = -1) -> None:
        """
        psom.Mapping's prepared call on a PreparedCompletion: metric p (k), order (query column of each searched component), the result columns returned, the threads (workers) of batches of at least parallel_from queries, and the columns of a query (query_width; -1: k).
        """

    def one(self, values: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], out: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu')]) -> int:
        """
        One query (k,) into out (len(columns),): its status code (0: MATCHED), or -1 (nothing done) for non-finite values.
        """

    def many(self, values: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], out: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu')], status: Annotated[NDArray[numpy.int8], dict(shape=(None,), order='C', device='cpu')] | None = None) -> int:
        """
        Queries (B, k) into out (B, len(columns)) (and each status code into status, int8 (B,), unless None): the number not MATCHED, or -1 (nothing done) for non-finite values.
        """

    @property
    def prepared(self) -> object: ...

    @property
    def query_width(self) -> int: ...

def ranked_nodes(WT: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], x: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], p: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], index: Annotated[NDArray[numpy.int64], dict(shape=(None, None), order='C', device='cpu')], dist: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu')]) -> None:
    """
    The count nodes nearest to each query (distances summed directly, ties to the lower index), nearest first.
    """

def damped_step(A: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], g: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], lam: float, delta: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu')]) -> None:
    """
    The search's damped Levenberg-Marquardt step (psom::damped_step) into delta.
    """

def evaluate(nodes: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], bary: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], diff: Annotated[NDArray[numpy.float64], dict(shape=(None, None, None), order='C', device='cpu', writable=False)], counts: Annotated[NDArray[numpy.int64], dict(shape=(None,), order='C', device='cpu', writable=False)], packed: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], k: int, s: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], w: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu')], Jt: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu')]) -> None:
    """
    w(s) (B, k) and the transposed Jacobian (B, m k; a (B, 0) Jt: values only) of the tensor-product manifold (psom::TensorEvaluator), every point in one call with the GIL released (PSOM._value_and_jacobian: Completion.error's Jacobians at s*).
    """

def answer_error(sigma: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], Jt: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], p: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], m: int, e: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu')], ok: Annotated[NDArray[numpy.bool_], dict(shape=(None,), order='C', device='cpu')]) -> None:
    """
    The error bars e (B, d) of inverse answers from the forward sigma (B, d), the transposed Jacobian Jt (B, m d) at s* and the metric p (B, d) (psom::answer_error: the implicit function theorem), every query in one call with the GIL released; ok[b] is False (row b untouched) where J^T P J is singular or ill-conditioned (psom._error_bars.answer_error's pseudo-inverse takes those).
    """

def evaluate_hessian(nodes: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], bary: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], diff: Annotated[NDArray[numpy.float64], dict(shape=(None, None, None), order='C', device='cpu', writable=False)], diff2: Annotated[NDArray[numpy.float64], dict(shape=(None, None, None), order='C', device='cpu', writable=False)], counts: Annotated[NDArray[numpy.int64], dict(shape=(None,), order='C', device='cpu', writable=False)], packed: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], k: int, s: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], w: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu')], Jt: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu')], H: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu')]) -> None:
    """
    w, Jt and the second derivatives (B, m m k) of the tensor-product manifold, for tests.
    """

class LocalCompletion:
    def __init__(self, arg0: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], arg1: Annotated[NDArray[numpy.int64], dict(shape=(None,), order='C', device='cpu', writable=False)], arg2: Annotated[NDArray[numpy.int64], dict(shape=(None,), order='C', device='cpu', writable=False)], arg3: int, arg4: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], arg5: Annotated[NDArray[numpy.int64], dict(shape=(None,), order='C', device='cpu', writable=False)], arg6: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], arg7: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], arg8: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], arg9: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], arg10: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], arg11: int, arg12: float, arg13: float, arg14: float, arg15: float, arg16: bool, /) -> None: ...

    @property
    def width(self) -> int: ...

    def run(self, x: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], p: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], out: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu')], workers: int = 1) -> None:
        """Complete the queries into rows as PreparedCompletion.run does."""

class LocalWindows:
    def __init__(self, arg0: Annotated[NDArray[numpy.float64], dict(shape=(None, None, None), order='C', device='cpu', writable=False)], arg1: Annotated[NDArray[numpy.float64], dict(shape=(None, None, None), order='C', device='cpu', writable=False)], arg2: Annotated[NDArray[numpy.float64], dict(shape=(None, None, None, None), order='C', device='cpu', writable=False)], arg3: Annotated[NDArray[numpy.float64], dict(shape=(None, None, None, None), order='C', device='cpu', writable=False)], arg4: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], arg5: Annotated[NDArray[numpy.int64], dict(shape=(None,), order='C', device='cpu', writable=False)], arg6: Annotated[NDArray[numpy.int64], dict(shape=(None,), order='C', device='cpu', writable=False)], /) -> None: ...

def local_search(windows: LocalWindows, strides: Annotated[NDArray[numpy.int64], dict(shape=(None,), order='C', device='cpu', writable=False)], offsets2: Annotated[NDArray[numpy.int64], dict(shape=(None,), order='C', device='cpu', writable=False)], rule: int, rounds: int, flat: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], flat_out: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], x: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], p: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], reference: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], s: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu')], window_starts: Annotated[NDArray[numpy.int64], dict(shape=(None, None), order='C', device='cpu')], spans: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], lower: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], upper: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], max_iter: int, xtol: float, ftol: float, lambda0: float, full_hessian: bool, cost: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu')], iterations: Annotated[NDArray[numpy.int64], dict(shape=(None,), order='C', device='cpu')], converged: Annotated[NDArray[numpy.bool_], dict(shape=(None,), order='C', device='cpu')], w: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu')]) -> None:
    """
    The Local-PSOM search of every query (psom.compiled.local_search), in place.
    """

def local_evaluate(windows: LocalWindows, strides: Annotated[NDArray[numpy.int64], dict(shape=(None,), order='C', device='cpu', writable=False)], offsets2: Annotated[NDArray[numpy.int64], dict(shape=(None,), order='C', device='cpu', writable=False)], flat: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], s: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], window_starts: Annotated[NDArray[numpy.int64], dict(shape=(None, None), order='C', device='cpu', writable=False)], w: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu')], Jt: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu')]) -> None:
    """
    w(s) (B, k) and the transposed Jacobian (B, m k; a (B, 0) Jt: values only) of a Local-PSOM's components flat (N, k) at each s (B, m) on its window (B, m: the first node per axis), every query in one call with the GIL released (psom::LocalSearch::evaluate_on; psom.compiled.local_evaluate).
    """

class RobotChain:
    """
    A serial revolute chain T(q) = C_0 R_0(s_0 q_0) C_1 ... C_n (psom/robotics.hpp).
    """

    def __init__(self, consts: Annotated[NDArray[numpy.float64], dict(shape=(None, 4, 4), order='C', device='cpu', writable=False)], axes: Annotated[NDArray[numpy.int64], dict(shape=(None,), order='C', device='cpu', writable=False)], signs: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)]) -> None: ...

    @property
    def n(self) -> int: ...

    @staticmethod
    def standard_dh(a: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], d: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], alpha: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], offset: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], base: Annotated[NDArray[numpy.float64], dict(shape=(4, 4), order='C', device='cpu', writable=False)], tool: Annotated[NDArray[numpy.float64], dict(shape=(4, 4), order='C', device='cpu', writable=False)]) -> RobotChain:
        """The chain of standard DH links Rz(q + offset) Tz(d) Tx(a) Rx(alpha)."""

    @staticmethod
    def modified_dh(a: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], d: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], alpha: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], offset: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], base: Annotated[NDArray[numpy.float64], dict(shape=(4, 4), order='C', device='cpu', writable=False)], tool: Annotated[NDArray[numpy.float64], dict(shape=(4, 4), order='C', device='cpu', writable=False)]) -> RobotChain:
        """The chain of modified DH links Rx(alpha) Tx(a) Rz(q + offset) Tz(d)."""

    def forward(self, q: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)]) -> tuple:
        """The tool frame (4, 4) at q and the base-frame Jacobian (6, n)."""

    def frame_errors(self, goals: Annotated[NDArray[numpy.float64], dict(shape=(None, 4, 4), order='C', device='cpu', writable=False)], q: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], position: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu')], angle: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu')]) -> None:
        """
        Position distance and rotation angle between the frames at q (B, n) and goals.
        """

class RobotArm:
    """
    A chain with limits, error weights, damping and its place in the whole robot's configuration (psom/robotics.hpp).
    """

    def __init__(self, chain: RobotChain, lower: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], upper: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], weights: Annotated[NDArray[numpy.float64], dict(shape=(6), order='C', device='cpu', writable=False)], proportional: bool, damping: float, configuration: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], columns: Annotated[NDArray[numpy.int64], dict(shape=(None,), order='C', device='cpu', writable=False)]) -> None: ...

    @property
    def n(self) -> int: ...

    @property
    def robot_joints(self) -> int: ...

    def solve(self, goals: Annotated[NDArray[numpy.float64], dict(shape=(None, 4, 4), order='C', device='cpu', writable=False)], start: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], residual_tol: float, max_iter: int, tol: float, q: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu')], success: Annotated[NDArray[numpy.bool_], dict(shape=(None,), order='C', device='cpu')], evaluations: Annotated[NDArray[numpy.int64], dict(shape=(None,), order='C', device='cpu')], position: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu')], angle: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu')], workers: int = 1) -> None:
        """
        The exact refinement of starts (B, n) towards goals (B, 4, 4) into the outputs.
        """

class RobotIK:
    """
    PSOM completion of goal frames, then the exact refinement (psom::robotics::InverseKinematics).
    """

    def __init__(self, completion: PreparedCompletion, metric: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], arm: RobotArm, slots: Annotated[NDArray[numpy.int64], dict(shape=(None,), order='C', device='cpu', writable=False)], joints: Annotated[NDArray[numpy.int64], dict(shape=(None,), order='C', device='cpu', writable=False)]) -> None: ...

    @property
    def width(self) -> int: ...

    @property
    def row_width(self) -> int: ...

    @property
    def seed_count(self) -> int: ...

    def seeds(self, features: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], joints: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], first: bool = False) -> None:
        """
        The fallback's seeds: configurations (count, n) in chain order and their pose components (count, 3 or 9); first: tried before the PSOM.
        """

    def run(self, goals: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], rigid_tol: float, residual_tol: float, max_iter: int, tol: float, out: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu')], workers: int = 1, q0: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)] | None = None, bounds: Annotated[NDArray[numpy.float64], dict(shape=(None, 2), order='C', device='cpu', writable=False)] | None = None, attempts: int = 32, separation: float = 0.5, jump: float = 0.5) -> int: ...

    def follow(self, goals: Annotated[NDArray[numpy.float64], dict(shape=(None, 4, 4), order='C', device='cpu', writable=False)], rigid_tol: float, residual_tol: float, max_iter: int, tol: float, out: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu')], q_start: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)] | None = None, bounds: Annotated[NDArray[numpy.float64], dict(shape=(None, 2), order='C', device='cpu', writable=False)] | None = None, attempts: int = 32, separation: float = 0.5, jump: float = 0.5) -> int: ...

    def run_all(self, goals: Annotated[NDArray[numpy.float64], dict(shape=(None, 4, 4), order='C', device='cpu', writable=False)], rigid_tol: float, residual_tol: float, max_iter: int, tol: float, solutions: Annotated[NDArray[numpy.float64], dict(shape=(None, None, None), order='C', device='cpu')], counts: Annotated[NDArray[numpy.int64], dict(shape=(None,), order='C', device='cpu')], distinct: float, workers: int = 1, q0: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)] | None = None, bounds: Annotated[NDArray[numpy.float64], dict(shape=(None, 2), order='C', device='cpu', writable=False)] | None = None, attempts: int = 32, separation: float = 0.5) -> int: ...

    def run_one(self, goal: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], rigid_tol: float, residual_tol: float, max_iter: int, tol: float, out: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu')], q0: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)] | None = None, bounds: Annotated[NDArray[numpy.float64], dict(shape=(None, 2), order='C', device='cpu', writable=False)] | None = None, attempts: int = 32, separation: float = 0.5, jump: float = 0.5) -> object: ...

def robotics_first_non_rigid(frames: Annotated[NDArray[numpy.float64], dict(shape=(None, 4, 4), order='C', device='cpu', writable=False)], tol: float) -> int:
    """
    Index of the first transform (B, 4, 4) that is not rigid to tol, or -1.
    """

kernel_rules: dict = ...

class KernelEvaluator:
    @property
    def m(self) -> int: ...

    @property
    def k(self) -> int: ...

    @property
    def centres(self) -> int: ...

    @property
    def lattice(self) -> bool:
        """
        Whether it evaluates in tensor form (a Gaussian over a lattice of centres).
        """

def kernel_evaluator(family: int, centres: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], scales: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], coefficients: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], poly: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], offset: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], half: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], axis_of: Annotated[NDArray[numpy.int64], dict(shape=(None,), order='C', device='cpu', writable=False)], tensor: bool = True) -> KernelEvaluator:
    """
    A psom::KernelEvaluator: centres (N, m), scales (m,), coefficients (N, k), poly (q, k) with q in {0, 1, 1 + m}, offset and half (m,), axis_of (k,); tensor=False: summed over the centres even where they form a lattice.
    """

def kernel_evaluate(evaluator: KernelEvaluator, s: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], w: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu')], jacobian: Annotated[NDArray[numpy.float64], dict(shape=(None, None, None), order='C', device='cpu')], workers: int = 1) -> None:
    """
    w (B, k) and the Jacobian (B, k, m; or shape (0, k, m): none) at s (B, m).
    """

def kernel_completion(search: KernelEvaluator, output: KernelEvaluator, d: int, position: Annotated[NDArray[numpy.int64], dict(shape=(None,), order='C', device='cpu', writable=False)], evaluated: Annotated[NDArray[numpy.int64], dict(shape=(None,), order='C', device='cpu', writable=False)], parameter: Annotated[NDArray[numpy.int64], dict(shape=(None,), order='C', device='cpu', writable=False)], spans: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], lower: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], upper: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], domain_lo: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], domain_hi: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], reference: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)], node_weights: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], start_nodes: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='C', device='cpu', writable=False)], max_iter: int, xtol: float, ftol: float, lambda0: float, residual_tol: float, gain_ratio: bool = True) -> PreparedCompletion:
    """
    A psom._core.PreparedCompletion over kernel evaluators, starting from the nearest of the start_nodes (N, m) by their node_weights (N, k); with N = 0 its run() reads each query's start point from the row's s slot. gain_ratio: the kernel search's damping update (CompletionOptions::gain_ratio); False: the lattice's factor rule.
    """
