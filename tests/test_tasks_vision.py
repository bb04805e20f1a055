import numpy as np

from psom.tasks import bigdipper, camera, cube, hand


def test_star_chart_shape_and_rotation_invariants():
    p = bigdipper.star_chart()
    assert p.shape == (7, 2)
    np.testing.assert_allclose(p.mean(0), 0.0, atol=1e-12)
    v = bigdipper.view(1.0, -2.0, 0.7)
    # A rigid motion keeps every pairwise distance and moves the centre of gravity.
    d0 = np.linalg.norm(p[:, None] - p[None], axis=-1)
    np.testing.assert_allclose(np.linalg.norm(v[:, None] - v[None], axis=-1), d0, atol=1e-12)
    np.testing.assert_allclose(v.mean(0), [1.0, -2.0], atol=1e-12)
    # Dubhe and Merak (the pointers) are the two stars farthest from Alkaid (end of the handle).
    far = np.argsort(np.linalg.norm(p - p[6], axis=1))[-2:]
    assert set(far) == {0, 1}


def test_bigdipper_embedding_layout():
    x = bigdipper.embedding([[0.5, 0.5, 0.0]])
    assert x.shape == (1, 17) and len(bigdipper.NAMES) == 17
    np.testing.assert_allclose(x[0, 3:5], bigdipper.star_chart()[0] + 0.5)


def test_cube_corners_project_where_a_hand_computation_says():
    # phi = 90 deg about the optical axis: corner (x, y, z) -> (-y, x, z); depth 3, focal 1.
    u = cube.corner_images([[np.pi / 2, 0.0, 0.0, 3.0]])[0]
    for corner, img in zip(cube.CORNERS, u):
        x, y, z = -corner[1], corner[0], corner[2] + 3.0
        np.testing.assert_allclose(img, [x / z, y / z], atol=1e-12)
    # psi = 90 deg about x: the (-,-,-) corner goes to (-1/2, +1/2, -1/2) + depth.
    u = cube.corner_images([[0.0, 0.0, np.pi / 2, 2.0]])[0]
    np.testing.assert_allclose(u[0], [-0.5 / 1.5, 0.5 / 1.5], atol=1e-12)


def test_cube_embedding_holds_rotation_columns_and_inputs_are_not_coplanar():
    x = cube.embedding([[0.1, 0.2, 0.3, 3.0]])[0]
    R = camera.rpy(0.1, 0.2, 0.3)
    np.testing.assert_allclose(x[cube.N_COLUMNS], R[:, 0])
    np.testing.assert_allclose(x[cube.O_COLUMNS], R[:, 1])
    assert x.shape == (26,) and len(cube.NAMES) == 26
    P = cube.CORNERS[:4]
    assert abs(np.linalg.det(P[1:] - P[0])) > 0.5


def test_hand_images_binary_and_fingertip_on_the_shape():
    img = hand.render(0.0, 0.0)
    assert img.shape == (80, 80) and img.dtype == bool
    assert 0.05 < img.mean() < 0.5
    u, v = hand.fingertip(0.0, 0.0)
    assert img[int(v) + 1, int(u)]                 # just below the tip is finger
    assert not img[max(int(v) - 4, 0), int(u)]     # above it is background
    # Closing the hand pulls the index tip down; turning it moves it sideways.
    assert hand.fingertip(1.0, 0.0)[1] > v + 10
    assert abs(hand.fingertip(0.5, 60.0)[0] - hand.fingertip(0.5, -60.0)[0]) > 5


def test_hand_features_are_normalised_mask_products():
    f = hand.features(np.ones((2, 80, 80), bool))
    np.testing.assert_allclose(f, 1.0)
    f = hand.features(hand.render(0.5, 30.0))
    assert f.shape == (9,) and np.all((f >= 0) & (f <= 1))
