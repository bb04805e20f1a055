"""Batched forward kinematics of serial robot chains in standard Denavit-Hartenberg form.

Used to generate training and test data for the Puma 560 experiments of the book
(Sect. 8.2-8.4) and to measure Cartesian errors of predicted joint angles. Link i
contributes A_i = Rz(q_i + offset_i) Tz(d_i) Tx(a_i) Rx(alpha_i); a tool of length
``tool_lz`` sits along the z axis of the last frame. Lengths are in metres, angles
in radians.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import NonFiniteError, PSOMError, ShapeError

__all__ = ["PUMA_BOOK_RANGES_DEG", "DHChain", "pose_vectors", "puma560"]

#: Joint ranges of the book's Puma experiments in degrees, one (lo, hi) row per joint
#: (Sect. 8.2): theta1 in [-135, -45], theta2 in [-180, -100], theta3 in [-35, 55],
#: theta4 in [-45, 45], theta5 in [-90, 0], theta6 in [45, 135].
PUMA_BOOK_RANGES_DEG = np.array([[-135.0, -45.0], [-180.0, -100.0], [-35.0, 55.0],
                                 [-45.0, 45.0], [-90.0, 0.0], [45.0, 135.0]])
PUMA_BOOK_RANGES_DEG.setflags(write=False)

_PUMA560 = {
    # Fu, Gonzalez & Lee (1987), "Robotics: Control, Sensing, Vision and Intelligence".
    "fgl": {"a": (0.0, 0.4318, -0.02032, 0.0, 0.0, 0.0),
            "d": (0.0, 0.14909, 0.0, 0.43307, 0.0, 0.0),
            "alpha_deg": (-90.0, 0.0, 90.0, -90.0, 90.0, 0.0)},
    # Corke's Robotics Toolbox, models.DH.Puma560 (d1 includes the pedestal).
    "corke": {"a": (0.0, 0.4318, 0.0203, 0.0, 0.0, 0.0),
              "d": (0.67183, 0.0, 0.15005, 0.4318, 0.0, 0.0),
              "alpha_deg": (90.0, 0.0, -90.0, 90.0, -90.0, 0.0)},
}


def pose_vectors(T: ArrayLike) -> NDArray[np.float64]:
    """The nine pose components (r, a, n) of homogeneous transforms, the book's pose space.

    r is the origin (fourth column), a the approach (third) and n the normal (first)
    column of T (Eq. 8.1); o = a x n carries no further information (Sect. 8.2).

    Parameters
    ----------
    T : array_like, shape (..., 4, 4)

    Returns
    -------
    ndarray, shape (..., 9)

    Examples
    --------
    >>> pose_vectors(np.eye(4))
    array([0., 0., 0., 0., 0., 1., 1., 0., 0.])
    """
    T = np.asarray(T, dtype=float)
    if T.shape[-2:] != (4, 4):
        raise ShapeError(f"transforms must have shape (..., 4, 4), got {T.shape}")
    return np.concatenate([T[..., :3, 3], T[..., :3, 2], T[..., :3, 0]], axis=-1)


def _vector(values: ArrayLike, name: str, n: int | None = None) -> NDArray[np.float64]:
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 1 or (n is not None and arr.size != n):
        want = f"({n},)" if n is not None else "(n,)"
        raise ShapeError(f"{name} must have shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(f"{name} holds NaN or infinity: {arr}")
    return arr


class DHChain:
    """A serial chain of revolute joints in standard DH convention, with a tool along z.

    Parameters
    ----------
    a, d, alpha : array_like, shape (n,)
        Link lengths, link offsets (metres) and twists (radians).
    offset : array_like, shape (n,), optional
        Joint angle offsets added to q (radians); zeros by default.
    tool_lz : float
        Tool length along the z axis of the last frame (metres).

    Examples
    --------
    A planar two-link arm with unit links, stretched out along x:

    >>> arm = DHChain(a=[1.0, 1.0], d=[0.0, 0.0], alpha=[0.0, 0.0])
    >>> arm.position([0.0, 0.0])
    array([2., 0., 0.])
    """

    def __init__(self, a: ArrayLike, d: ArrayLike, alpha: ArrayLike,
                 offset: ArrayLike | None = None, tool_lz: float = 0.0) -> None:
        self.a = _vector(a, "a")
        n = self.a.size
        if n == 0:
            raise ShapeError("a DH chain needs at least one link")
        self.d = _vector(d, "d", n)
        self.alpha = _vector(alpha, "alpha", n)
        self.offset = np.zeros(n) if offset is None else _vector(offset, "offset", n)
        self.tool_lz = float(tool_lz)
        if not np.isfinite(self.tool_lz):
            raise NonFiniteError(f"tool_lz must be finite, got {tool_lz!r}")
        for arr in (self.a, self.d, self.alpha, self.offset):
            arr.setflags(write=False)

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.a.size

    def _angles(self, q: ArrayLike) -> NDArray[np.float64]:
        q = np.asarray(q, dtype=float)
        if q.ndim == 0 or q.shape[-1] != self.n:
            raise ShapeError(f"joint angles must have shape (..., {self.n}), got {q.shape}")
        if not np.all(np.isfinite(q)):
            raise NonFiniteError("joint angles hold NaN or infinity")
        return q

    def frames(self, q: ArrayLike) -> NDArray[np.float64]:
        """All link frames from the base to the tool, T_0 = I, T_i = A_1 ... A_i, tool last.

        Parameters
        ----------
        q : array_like, shape (..., n)
            Joint angles in radians.

        Returns
        -------
        ndarray, shape (..., n + 2, 4, 4)
            Base frame, the n link frames, then the tool frame (for drawing the arm).

        Examples
        --------
        >>> puma560().frames(np.zeros(6)).shape
        (8, 4, 4)
        """
        theta = self._angles(q) + self.offset
        ct, st = np.cos(theta), np.sin(theta)
        ca, sa = np.cos(self.alpha), np.sin(self.alpha)
        A = np.zeros(theta.shape + (4, 4))
        A[..., 0, 0], A[..., 0, 1], A[..., 0, 2] = ct, -st * ca, st * sa
        A[..., 1, 0], A[..., 1, 1], A[..., 1, 2] = st, ct * ca, -ct * sa
        A[..., 2, 1], A[..., 2, 2] = sa, ca
        A[..., 0, 3], A[..., 1, 3], A[..., 2, 3] = self.a * ct, self.a * st, self.d
        A[..., 3, 3] = 1.0
        out = np.empty(theta.shape[:-1] + (self.n + 2, 4, 4))
        out[..., 0, :, :] = np.eye(4)
        for i in range(self.n):  # a loop over the few links, vectorized over the batch
            out[..., i + 1, :, :] = out[..., i, :, :] @ A[..., i, :, :]
        # The tool shifts the origin along the last z axis; the rotation is unchanged.
        out[..., -1, :, :] = out[..., -2, :, :]
        out[..., -1, :3, 3] += self.tool_lz * out[..., -2, :3, 2]
        return out

    def fk(self, q: ArrayLike) -> NDArray[np.float64]:
        """Tool frames T = A_1 ... A_n Tz(tool_lz).

        Parameters
        ----------
        q : array_like, shape (..., n)
            Joint angles in radians.

        Returns
        -------
        ndarray, shape (..., 4, 4)
            Homogeneous transforms [[n o a r], [0 0 0 1]] (Eq. 8.1).

        Examples
        --------
        >>> T = puma560().fk(np.zeros((10, 6)))
        >>> T.shape
        (10, 4, 4)
        """
        return self.frames(q)[..., -1, :, :]

    def position(self, q: ArrayLike) -> NDArray[np.float64]:
        """Tool-point positions r, shape (..., 3), for angles of shape (..., n).

        Examples
        --------
        >>> puma560().position(np.zeros(6)).shape
        (3,)
        """
        return self.fk(q)[..., :3, 3]

    def pose(self, q: ArrayLike) -> NDArray[np.float64]:
        """The nine pose components (r, a, n) of the book's 15-D embedding, shape (..., 9).

        r is the tool position (metres), a the approach and n the normal vector (see
        `pose_vectors`).

        Examples
        --------
        >>> puma560().pose(np.zeros((2, 6))).shape
        (2, 9)
        """
        return pose_vectors(self.fk(q))

    def embedding(self, q: ArrayLike, *, orientation: bool = True) -> NDArray[np.float64]:
        """The book's embedding vectors x = (q, r, a, n), or (q, r) without orientation.

        Parameters
        ----------
        q : array_like, shape (..., n)
        orientation : bool
            True: the 15-D vectors of Sect. 8.2 for a six-joint arm (n + 9 components);
            False: angles and position only (n + 3 components).

        Returns
        -------
        ndarray, shape (..., n + 9) or (..., n + 3)

        Examples
        --------
        >>> puma560().embedding(np.zeros(6)).shape
        (15,)
        """
        q = self._angles(q)
        feats = self.pose(q) if orientation else self.position(q)
        return np.concatenate([q, feats], axis=-1)

    def with_tool(self, tool_lz: float) -> DHChain:
        """The same chain with another tool length (metres)."""
        return DHChain(self.a, self.d, self.alpha, self.offset, tool_lz)

    def __repr__(self) -> str:
        return f"DHChain(n={self.n}, tool_lz={self.tool_lz})"


def puma560(variant: str = "fgl", tool_lz: float = 0.0) -> DHChain:
    """The Puma 560 arm in standard DH form.

    Parameters
    ----------
    variant : {"fgl", "corke"}
        "fgl": the parameters of Fu, Gonzalez & Lee (1987), a2 = 431.8 mm,
        a3 = -20.32 mm, d2 = 149.09 mm, d4 = 433.07 mm, alpha = (-90, 0, 90, -90,
        90, 0) deg; with the book's joint ranges the arm reaches forward, gripper down,
        and the book's Tables 8.2/8.3 are reproduced with it. "corke": the
        ``models.DH.Puma560`` of Corke's Robotics Toolbox (d1 = 671.83 mm including the
        pedestal, alpha = (90, 0, -90, 90, -90, 0) deg).
    tool_lz : float
        Tool length along the last z axis in metres.

    Returns
    -------
    DHChain

    Examples
    --------
    >>> arm = puma560("fgl", tool_lz=0.2)
    >>> np.round(arm.position(np.zeros(6)), 5)
    array([0.41148, 0.14909, 0.63307])
    """
    params = _PUMA560.get(variant)
    if params is None:
        raise PSOMError(f"unknown Puma 560 variant {variant!r}; expected one of {sorted(_PUMA560)}")
    return DHChain(params["a"], params["d"], np.radians(params["alpha_deg"]), tool_lz=tool_lz)
