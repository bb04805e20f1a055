import numpy as np
import pytest

from psom.errors import NonFiniteError, ShapeError
from psom.tasks.camera import (PinholeCamera, homogeneous, look_at, pose, project, rot_x, rot_y,
                               rot_z, rpy, transform, translation)


def test_unit_rotations_are_right_handed():
    e = np.eye(3)
    assert np.allclose(rot_z(np.pi / 2) @ e[0], e[1])
    assert np.allclose(rot_x(np.pi / 2) @ e[1], e[2])
    assert np.allclose(rot_y(np.pi / 2) @ e[2], e[0])


def test_rpy_order_and_orthonormality():
    rng = np.random.default_rng(0)
    a = rng.uniform(-np.pi, np.pi, (5, 3))
    R = rpy(a[:, 0], a[:, 1], a[:, 2])
    assert R.shape == (5, 3, 3)
    assert np.allclose(R @ R.transpose(0, 2, 1), np.eye(3))
    assert np.allclose(np.linalg.det(R), 1.0)
    # psi (about x) is applied first, phi (about z) last
    assert np.allclose(R[2], rot_z(a[2, 0]) @ rot_y(a[2, 1]) @ rot_x(a[2, 2]))


def test_pose_is_the_chain_of_four_homogeneous_transforms():
    phi, theta, psi, z = 0.3, -0.2, 0.5, 4.0
    chain = (translation([0, 0, z]) @ homogeneous(rot_z(phi), np.zeros(3))
             @ homogeneous(rot_y(theta), np.zeros(3)) @ homogeneous(rot_x(psi), np.zeros(3)))
    assert np.allclose(pose(phi, theta, psi, z), chain)
    pts = np.random.default_rng(1).normal(size=(7, 3))
    assert np.allclose(transform(pose(phi, theta, psi, z), pts),
                       pts @ rpy(phi, theta, psi).T + [0, 0, z])


def test_transform_broadcasts_batches_of_poses_over_points():
    T = pose(np.array([0.0, 0.1, 0.2]), 0.0, 0.0, 3.0)
    pts = np.random.default_rng(2).normal(size=(4, 3))
    out = transform(T[:, None], pts)
    assert out.shape == (3, 4, 3)
    assert np.allclose(out[1], transform(T[1], pts))


def test_aimed_camera_maps_fixation_point_to_principal_point():
    rng = np.random.default_rng(3)
    target = np.array([0.1, 0.4, 0.0])
    for _ in range(5):
        pos = target + rng.normal(size=3) * [1, 1, 0.2] + [0, 0, 0.8]
        cam = PinholeCamera.aimed(pos, target, focal=700.0, center=(320, 240), roll=0.1)
        assert np.allclose(cam.project(target), [320, 240])
        R = cam.rotation
        assert np.allclose(R.T @ R, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)
        X = rng.normal(size=(6, 3)) * 0.1 + target
        assert np.allclose(cam.to_world(cam.to_camera(X)), X)
        # the ray through a point's image passes through the point
        d = cam.ray(cam.project(X))
        v = X - pos
        assert np.allclose(np.cross(d, v), 0, atol=1e-12)


def test_zero_roll_keeps_world_up_upwards_in_the_image():
    cam = PinholeCamera.aimed([0, -2, 0], [0, 0, 0], focal=100.0)
    u = cam.project([[0, 0, 0.1], [0.1, 0, 0]])
    assert u[0, 1] < 0 and abs(u[0, 0]) < 1e-12      # up -> smaller v
    assert u[1, 0] > 0                               # world +x is image right seen along +y


def test_projection_formula():
    assert np.allclose(project([2.0, -1.0, 4.0], 100.0, (10, 20)), [60.0, -5.0])


def test_bad_input():
    with pytest.raises(NonFiniteError):
        project([0.0, 0.0, -1.0], 1.0)
    with pytest.raises(ShapeError):
        look_at([0, 0, 0], [0, 0, 0])
    with pytest.raises(ShapeError):
        look_at([0, 0, 0], [0, 0, 1])                 # parallel to up
    with pytest.raises(ShapeError):
        transform(np.eye(3), [1, 2, 3])
    with pytest.raises(ShapeError):
        PinholeCamera(np.zeros(2), np.eye(3))
