"""Pinhole camera geometry: roll-pitch-yaw rotations, look-at aiming and projection.

Conventions (Fu, Gonzalez & Lee 1987, as used in Sect. 7.2 and 9.3):

- Angles are in radians. ``rpy(phi, theta, psi) = Rz(phi) @ Ry(theta) @ Rx(psi)``: the
  unit rotations are applied from right to left, psi (about x) first, then theta
  (about y), then phi (about z).
- The object pose of Sect. 7.2 is ``pose(phi, theta, psi, z) = Trans(0, 0, z) @ rpy(...)``,
  mapping object-frame points to camera-frame points (the camera looks along +z).
- A camera frame has its optical axis along +z, image x (columns, u) to the right and
  image y (rows, v) downwards. ``project`` maps camera-frame points to pixels
  ``u = f x / z + cu``, ``v = f y / z + cv``.
- `PinholeCamera` stores the camera-to-world rotation (its columns are the
  camera axes in world coordinates) and the centre of projection in world coordinates.

Every function is batched: leading dimensions broadcast.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import NonFiniteError, ShapeError

__all__ = ["rot_x", "rot_y", "rot_z", "rpy", "homogeneous", "translation", "pose",
           "transform", "look_at", "project", "PinholeCamera"]


def _axis_rotation(angle: ArrayLike, i: int, j: int) -> NDArray[np.float64]:
    a = np.asarray(angle, dtype=float)
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3))
    R[..., 3 - i - j, 3 - i - j] = 1.0
    R[..., i, i] = c
    R[..., j, j] = c
    R[..., i, j] = -s
    R[..., j, i] = s
    return R


def rot_x(angle: ArrayLike) -> NDArray[np.float64]:
    """Rotation about x by ``angle`` (radians): shape (...) -> (..., 3, 3)."""
    return _axis_rotation(angle, 1, 2)


def rot_y(angle: ArrayLike) -> NDArray[np.float64]:
    """Rotation about y by ``angle`` (radians): shape (...) -> (..., 3, 3)."""
    return _axis_rotation(angle, 2, 0)


def rot_z(angle: ArrayLike) -> NDArray[np.float64]:
    """Rotation about z by ``angle`` (radians): shape (...) -> (..., 3, 3)."""
    return _axis_rotation(angle, 0, 1)


def rpy(phi: ArrayLike, theta: ArrayLike, psi: ArrayLike) -> NDArray[np.float64]:
    """Roll-pitch-yaw rotation ``Rz(phi) Ry(theta) Rx(psi)`` (radians), broadcast to (..., 3, 3).

    Examples
    --------
    >>> R = rpy(0.0, 0.0, np.pi / 2)          # a pure rotation about x
    >>> np.round(R @ [0.0, 1.0, 0.0], 12)
    array([0., 0., 1.])
    """
    return rot_z(phi) @ rot_y(theta) @ rot_x(psi)


def homogeneous(R: ArrayLike, t: ArrayLike) -> NDArray[np.float64]:
    """Homogeneous transforms: rotations (..., 3, 3) and translations (..., 3) -> (..., 4, 4)."""
    R = np.asarray(R, dtype=float)
    t = np.asarray(t, dtype=float)
    if R.shape[-2:] != (3, 3) or t.shape[-1:] != (3,):
        raise ShapeError(f"need R of shape (..., 3, 3) and t of shape (..., 3), got {R.shape} "
                         f"and {t.shape}")
    lead = np.broadcast_shapes(R.shape[:-2], t.shape[:-1])
    T = np.zeros(lead + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def translation(t: ArrayLike) -> NDArray[np.float64]:
    """Pure translations (..., 3) -> (..., 4, 4)."""
    t = np.asarray(t, dtype=float)
    return homogeneous(np.broadcast_to(np.eye(3), t.shape[:-1] + (3, 3)), t)


def pose(phi: ArrayLike, theta: ArrayLike, psi: ArrayLike, z: ArrayLike) -> NDArray[np.float64]:
    """Object pose of Sect. 7.2: ``Trans(0, 0, z) Rz(phi) Ry(theta) Rx(psi)`` -> (..., 4, 4).

    Maps object-frame points to camera-frame points (radians, z in length units).

    Examples
    --------
    >>> T = pose(0.0, 0.0, 0.0, 4.0)
    >>> transform(T, [1.0, 0.0, 0.0])
    array([1., 0., 4.])
    """
    z = np.asarray(z, dtype=float)
    R = rpy(phi, theta, psi)
    t = np.zeros(np.broadcast_shapes(R.shape[:-2], z.shape) + (3,))
    t[..., 2] = z
    return homogeneous(R, t)


def transform(T: ArrayLike, points: ArrayLike) -> NDArray[np.float64]:
    """Apply homogeneous transforms (..., 4, 4) to points (..., 3) -> (..., 3).

    Leading dimensions broadcast, so one transform (4, 4) maps a batch (N, 3) and a
    batch of transforms (B, 1, 4, 4) maps (N, 3) points to (B, N, 3).
    """
    T = np.asarray(T, dtype=float)
    p = np.asarray(points, dtype=float)
    if T.shape[-2:] != (4, 4) or p.shape[-1:] != (3,):
        raise ShapeError(f"need T of shape (..., 4, 4) and points of shape (..., 3), got {T.shape} "
                         f"and {p.shape}")
    return np.einsum("...ij,...j->...i", T[..., :3, :3], p) + T[..., :3, 3]


def look_at(position: ArrayLike, target: ArrayLike, up: ArrayLike = (0.0, 0.0, 1.0),
            roll: ArrayLike = 0.0) -> NDArray[np.float64]:
    """Camera-to-world rotation of a camera at ``position`` aimed at ``target``.

    Parameters
    ----------
    position, target : array_like, shape (..., 3)
        Centre of projection and fixation point (world coordinates).
    up : array_like, shape (3,) or (..., 3)
        World direction that appears "up" (towards -v) in the image at zero roll.
    roll : float or array_like, shape (...)
        Rotation of the camera about its own optical axis (radians), applied after aiming.

    Returns
    -------
    ndarray, shape (..., 3, 3)
        Columns: camera x (image right), y (image down), z (optical axis) in world coordinates.

    Examples
    --------
    >>> R = look_at([0.0, -2.0, 0.0], [0.0, 0.0, 0.0])
    >>> np.round(R[:, 2], 12)                 # looks along +y
    array([0., 1., 0.])
    """
    position = np.asarray(position, dtype=float)
    target = np.asarray(target, dtype=float)
    up = np.asarray(up, dtype=float)
    zc = target - position
    norm = np.linalg.norm(zc, axis=-1, keepdims=True)
    if np.any(norm == 0):
        raise ShapeError("camera position and target coincide; the viewing direction is undefined")
    zc = zc / norm
    xc = np.cross(zc, up)
    nx = np.linalg.norm(xc, axis=-1, keepdims=True)
    if np.any(nx < 1e-12):
        raise ShapeError("viewing direction is parallel to 'up'; choose another up vector")
    xc = xc / nx
    yc = np.cross(zc, xc)
    R = np.stack([xc, yc, zc], axis=-1)
    return R @ rot_z(roll)


def project(points_camera: ArrayLike, focal: float,
            center: ArrayLike = (0.0, 0.0)) -> NDArray[np.float64]:
    """Pinhole projection of camera-frame points (..., 3) to pixels (..., 2).

    ``u = focal * x / z + center[0]``, ``v = focal * y / z + center[1]``. Points at or
    behind the centre of projection (z <= 0) raise [`NonFiniteError`][psom.NonFiniteError].
    """
    p = np.asarray(points_camera, dtype=float)
    if p.shape[-1:] != (3,):
        raise ShapeError(f"points must have shape (..., 3), got {p.shape}")
    z = p[..., 2:3]
    if np.any(z <= 0):
        raise NonFiniteError("a point lies at or behind the camera (z <= 0); it has no image")
    return focal * p[..., :2] / z + np.asarray(center, dtype=float)


@dataclass
class PinholeCamera:
    """A pinhole camera placed in the world.

    Attributes
    ----------
    position : ndarray, shape (3,)
        Centre of projection in world coordinates.
    rotation : ndarray, shape (3, 3)
        Camera-to-world rotation (columns are the camera axes in world coordinates).
    focal : float
        Focal length in pixels.
    center : ndarray, shape (2,)
        Principal point in pixels.

    Examples
    --------
    >>> cam = PinholeCamera.aimed([0.0, -1.0, 0.5], [0.0, 0.0, 0.0], focal=500.0)
    >>> np.round(cam.project([0.0, 0.0, 0.0]), 9)   # the fixation point maps to the centre
    array([0., 0.])
    """

    position: NDArray[np.float64]
    rotation: NDArray[np.float64]
    focal: float = 1.0
    center: NDArray[np.float64] = field(default_factory=lambda: np.zeros(2))

    def __post_init__(self) -> None:
        self.position = np.asarray(self.position, dtype=float)
        self.rotation = np.asarray(self.rotation, dtype=float)
        self.center = np.asarray(self.center, dtype=float)
        self.focal = float(self.focal)
        shapes = (self.position.shape, self.rotation.shape, self.center.shape)
        if shapes != ((3,), (3, 3), (2,)):
            raise ShapeError(f"need position (3,), rotation (3, 3) and center (2,), got "
                             f"{self.position.shape}, {self.rotation.shape}, {self.center.shape}")
        if not (np.all(np.isfinite(self.position)) and np.all(np.isfinite(self.rotation))
                and np.isfinite(self.focal) and self.focal > 0):
            raise NonFiniteError("camera position/rotation must be finite and focal > 0")

    @classmethod
    def aimed(cls, position: ArrayLike, target: ArrayLike, *, focal: float = 1.0,
              center: ArrayLike = (0.0, 0.0), up: ArrayLike = (0.0, 0.0, 1.0),
              roll: float = 0.0) -> PinholeCamera:
        """A camera at ``position``, its optical axis through ``target`` (see `look_at`)."""
        return cls(np.asarray(position, dtype=float), look_at(position, target, up, roll),
                   focal, np.asarray(center, dtype=float))

    def to_camera(self, points_world: ArrayLike) -> NDArray[np.float64]:
        """World points (..., 3) -> camera-frame points (..., 3)."""
        return (np.asarray(points_world, dtype=float) - self.position) @ self.rotation

    def to_world(self, points_camera: ArrayLike) -> NDArray[np.float64]:
        """Camera-frame points (..., 3) -> world points (..., 3)."""
        return np.asarray(points_camera, dtype=float) @ self.rotation.T + self.position

    def project(self, points_world: ArrayLike) -> NDArray[np.float64]:
        """World points (..., 3) -> pixel coordinates (..., 2)."""
        return project(self.to_camera(points_world), self.focal, self.center)

    def ray(self, pixels: ArrayLike) -> NDArray[np.float64]:
        """Unit viewing directions (world frame) through pixels (..., 2) -> (..., 3)."""
        uv = (np.asarray(pixels, dtype=float) - self.center) / self.focal
        d = np.concatenate([uv, np.ones(uv.shape[:-1] + (1,))], axis=-1) @ self.rotation.T
        return d / np.linalg.norm(d, axis=-1, keepdims=True)

    @property
    def matrix(self) -> NDArray[np.float64]:
        """Camera-to-world homogeneous transform (4, 4)."""
        return homogeneous(self.rotation, self.position)
