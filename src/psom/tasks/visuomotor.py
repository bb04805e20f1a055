"""Simulated visuo-motor set-ups of Sect. 9.3.2 (one camera) and 9.3.3 (two cameras).

World frame in millimetres: the table is the plane z = 0 and the centre of the
robot's work space is the origin. A camera stands at a fixed height on a tripod
at horizontal distance ``radius`` from the work-space centre, in direction
``azimuth`` (radians, 0 is the -y side of the table), and is re-aimed after every
move so that a fixation point stays at the principal point of the image (fixed
focal length and zero roll). One observation of an auxiliary reference point,
``u_ref``, then encodes the camera position (the context of the Meta-PSOM).

The T-PSOM of a camera position is the PSOM through a lattice of end-effector
positions xi_i (shared by all camera positions) and their images u_i:

- monocular: a 3 x 3 grid on the table, components ``[x, y, u, v]``;
- stereo: a 3 x 3 x 3 grid in space, components ``[x, y, z, theta1..theta6, uL, vL,
  uR, vR]`` with the Puma joint angles that put the gripper there (pointing down).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import PSOMError
from .._manifold import PSOM
from .camera import PinholeCamera

if TYPE_CHECKING:
    from ..kinematics import DHChain

__all__ = ["MonocularSetup", "StereoSetup", "STEREO_NAMES", "lattice", "observe", "puma_angles"]


def observe(camera: PinholeCamera, points: ArrayLike, noise: float = 0.0,
            rng: np.random.Generator | None = None) -> NDArray[np.float64]:
    """Detected images of points (..., 3) -> (..., 2): uniform +-``noise`` pixel error.

    Examples
    --------
    >>> cam = PinholeCamera.aimed([0.0, -1000.0, 500.0], [0.0, 0.0, 0.0], focal=800.0)
    >>> observe(cam, np.zeros(3)).round(9) + 0.0
    array([0., 0.])
    """
    if noise < 0 or not np.isfinite(noise):
        raise PSOMError(f"noise must be a finite number >= 0, got {noise!r}")
    u = camera.project(points)
    if noise > 0:
        if rng is None:
            raise PSOMError("noise > 0 needs a random generator: "
                            "pass rng=np.random.default_rng(seed)")
        u = u + rng.uniform(-noise, noise, u.shape)
    return u


def lattice(sizes: Iterable[float], shape: Iterable[int]) -> NDArray[np.float64]:
    """Centred rectangular grid of points: sizes (k,) mm, shape (k,) -> (*shape, k)."""
    axes = [np.linspace(-s / 2, s / 2, n) for s, n in zip(sizes, shape)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)


@dataclass
class MonocularSetup:
    """One camera watching the table (Sect. 9.3.2, Fig. 9.6).

    Attributes
    ----------
    height : float
        Tripod height of the centre of projection above the table (mm).
    radii : (float, float)
        Range of horizontal distances from the work-space centre (mm).
    sector : float
        Azimuth range of the camera positions, centred on 0 (radians).
    fixation : ndarray, shape (3,)
        Point kept at the principal point of the image.
    reference : ndarray, shape (3,)
        Auxiliary reference point whose image is the context observation.
    focal : float
        Focal length (pixels); the principal point is ``center``.
    workspace : float
        Side of the square of end-effector positions on the table (mm).
    grid : int
        T-PSOM nodes per side.
    """

    height: float = 800.0
    radii: tuple[float, float] = (650.0, 1650.0)
    sector: float = np.radians(50.0)
    fixation: np.ndarray = None  # type: ignore[assignment]
    reference: np.ndarray = None  # type: ignore[assignment]
    focal: float = 800.0
    center: tuple[float, float] = (320.0, 240.0)
    workspace: float = 300.0
    grid: int = 3

    def __post_init__(self) -> None:
        self.fixation = np.zeros(3) if self.fixation is None else np.asarray(self.fixation, float)
        # a cone tip beside the work space: its image moves with both radius and azimuth
        self.reference = (np.array([120.0, -100.0, 150.0]) if self.reference is None
                          else np.asarray(self.reference, float))

    def camera(self, radius: float, azimuth: float) -> PinholeCamera:
        """The camera at horizontal distance ``radius`` and ``azimuth``, aimed at the fixation."""
        # the tripod height is measured from the table, not from the fixation point
        pos = self.fixation + [radius * np.sin(azimuth), -radius * np.cos(azimuth), 0.0]
        pos[2] = self.height
        return PinholeCamera.aimed(pos, self.fixation, focal=self.focal, center=self.center)

    def prototype_positions(self, n: int = 3) -> NDArray[np.float64]:
        """(radius, azimuth) of the n x n radial grid of training positions -> (n, n, 2)."""
        r = np.linspace(*self.radii, n)
        a = np.linspace(-self.sector / 2, self.sector / 2, n)
        return np.stack(np.meshgrid(r, a, indexing="ij"), axis=-1)

    def random_positions(self, count: int, rng: np.random.Generator) -> NDArray[np.float64]:
        """(count, 2) random (radius, azimuth) within the range of the training grid."""
        return np.column_stack([rng.uniform(*self.radii, count),
                                rng.uniform(-self.sector / 2, self.sector / 2, count)])

    def nodes(self) -> NDArray[np.float64]:
        """End-effector positions xi_i of the T-PSOM lattice on the table -> (grid, grid, 3)."""
        xy = lattice([self.workspace] * 2, [self.grid] * 2)
        return np.concatenate([xy, np.zeros(xy.shape[:-1] + (1,))], axis=-1) + self.fixation

    def random_points(self, count: int, rng: np.random.Generator) -> NDArray[np.float64]:
        """(count, 3) random end-effector positions on the table within the lattice square."""
        xy = rng.uniform(-self.workspace / 2, self.workspace / 2, (count, 2))
        return np.column_stack([xy, np.zeros(count)]) + self.fixation

    def t_psom(self, camera: PinholeCamera, noise: float = 0.0,
               rng: np.random.Generator | None = None) -> PSOM:
        """T-PSOM trained by visiting the lattice: components [x, y, u, v]."""
        xi = self.nodes()
        W = np.concatenate([xi[..., :2], observe(camera, xi, noise, rng)], axis=-1)
        return PSOM(W, names=["x", "y", "u", "v"])


def puma_angles(chain: DHChain, positions: ArrayLike, rotation: ArrayLike,
                q0: ArrayLike) -> NDArray[np.float64]:
    """Joint angles that put the tool at ``positions`` (N, 3) (metres) with a fixed ``rotation``.

    Damped least squares (scipy) from ``q0`` (6,) for each point in turn, each starting
    from the previous solution so that all stay on one solution branch; raises
    [`psom.errors.PSOMError`][] when a point is not reached (to 1e-9 m).
    """
    from scipy.optimize import least_squares

    R = np.asarray(rotation, dtype=float)
    out = []
    q = np.asarray(q0, dtype=float)
    for p in np.asarray(positions, dtype=float).reshape(-1, 3):
        def residual(qq: NDArray[np.float64], p: NDArray[np.float64] = p
                     ) -> NDArray[np.float64]:
            T = chain.fk(qq)
            return np.concatenate([T[:3, 3] - p, 0.1 * (T[:3, :3] - R)[:, [0, 2]].T.ravel()])

        sol = least_squares(residual, q, xtol=1e-14, ftol=1e-14, gtol=1e-14)
        if np.max(np.abs(sol.fun)) > 1e-9:
            raise PSOMError(f"the tool cannot reach {p} m with the requested orientation "
                            f"(residual {np.max(np.abs(sol.fun)):.2g})")
        q = sol.x
        out.append(q)
    return np.array(out)


@dataclass
class StereoSetup:
    """Two independently placed cameras and the Puma 560 (Sect. 9.3.3, Fig. 9.7).

    Coordinates are those of the Puma base frame (FGL parameters, z up) in mm. The
    gripper points straight down at every end-effector position. Each camera moves on
    its own n x n square grid of tripod positions (side ``square``, centred at
    horizontal distance ``distance`` from the work-space centre, in direction
    ``azimuths[side]`` measured from the line robot -> work space), at fixed height
    ``height`` above the work-space centre, re-aimed at the centre. Both cameras
    observe the same reference point for their context.

    Attributes
    ----------
    centre : ndarray, shape (3,)
        Work-space centre (mm).
    workspace : (float, float, float)
        Size of the lattice of end-effector positions (mm).
    """

    height: float = 500.0
    distance: float = 1250.0
    square: float = 1000.0
    azimuths: tuple[float, float] = (np.radians(-45.0), np.radians(45.0))
    focal: float = 800.0
    center: tuple[float, float] = (320.0, 240.0)
    workspace: tuple[float, float, float] = (400.0, 400.0, 300.0)
    grid: int = 3
    centre: np.ndarray = None  # type: ignore[assignment]
    reference: np.ndarray = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        self.centre = (np.array([100.0, 450.0, -150.0]) if self.centre is None
                       else np.asarray(self.centre, float))
        self.reference = (self.centre + [0.0, -250.0, 150.0] if self.reference is None
                          else np.asarray(self.reference, float))
        from ..kinematics import puma560

        self.robot = puma560("fgl")
        # gripper straight down: approach -z, normal +x
        self.tool_rotation = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
        self._angles: NDArray[np.float64] | None = None

    def camera(self, side: int, a: float, b: float) -> PinholeCamera:
        """Camera ``side`` (0 left, 1 right) at square coordinates (a, b) in [-1, 1]^2.

        ``a`` moves along the viewing direction (away from the work space for a > 0),
        ``b`` across it.
        """
        away = self.centre[:2] / np.linalg.norm(self.centre[:2])
        az = self.azimuths[side]
        c, s = np.cos(az), np.sin(az)
        radial = np.array([c * away[0] - s * away[1], s * away[0] + c * away[1], 0.0])
        across = np.array([-radial[1], radial[0], 0.0])
        pos = (self.centre + (self.distance + a * self.square / 2) * radial
               + b * self.square / 2 * across)
        pos[2] = self.centre[2] + self.height
        return PinholeCamera.aimed(pos, self.centre, focal=self.focal, center=self.center)

    def prototype_positions(self, n: int = 3) -> NDArray[np.float64]:
        """Square-grid coordinates (a, b) of the n x n training positions -> (n, n, 2)."""
        g = np.linspace(-1.0, 1.0, n)
        return np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1)

    def nodes(self) -> NDArray[np.float64]:
        """End-effector positions xi_i of the T-PSOM lattice -> (grid, grid, grid, 3), mm."""
        return lattice(self.workspace, [self.grid] * 3) + self.centre

    def random_points(self, count: int, rng: np.random.Generator) -> NDArray[np.float64]:
        """(count, 3) random end-effector positions inside the lattice box (mm)."""
        half = np.asarray(self.workspace) / 2
        return rng.uniform(-half, half, (count, 3)) + self.centre

    def node_angles(self) -> NDArray[np.float64]:
        """Puma joint angles (radians) of the lattice positions -> (grid, grid, grid, 6)."""
        if self._angles is None:
            q0 = np.radians([-90.0, -140.0, 10.0, 0.0, -45.0, 90.0])
            q = puma_angles(self.robot, self.nodes().reshape(-1, 3) / 1000.0,
                            self.tool_rotation, q0)
            self._angles = q.reshape(self.nodes().shape[:-1] + (6,))
        return self._angles

    def position(self, q: ArrayLike) -> NDArray[np.float64]:
        """Tool positions (mm) for joint angles (..., 6)."""
        return 1000.0 * self.robot.position(q)

    def t_psom(self, cameras: Iterable[PinholeCamera], noise: float = 0.0,
               rng: np.random.Generator | None = None) -> PSOM:
        """T-PSOM over the lattice: components [x, y, z, theta1..6, uL, vL, uR, vR]."""
        xi = self.nodes()
        images = [observe(cam, xi, noise, rng) for cam in cameras]
        W = np.concatenate([xi, self.node_angles()] + images, axis=-1)
        return PSOM(W, names=STEREO_NAMES)


#: Component names of the stereo T-PSOM.
STEREO_NAMES = ("x", "y", "z") + tuple(f"theta{i}" for i in range(1, 7)) + ("uL", "vL", "uR", "vR")
