import numpy as np

from psom import PSOM
from psom.tasks import surfaces, toymaps


def test_tilted_plane_lies_in_x2_plus_x3_equals_one_and_spans_the_cube():
    W = surfaces.tilted_plane()
    assert W.shape == (3, 3, 3)
    np.testing.assert_allclose(W[..., 1] + W[..., 2], 1.0)
    assert W.min() == 0.0 and W.max() == 1.0
    np.testing.assert_allclose(surfaces.plane_x2(0.3, 0.25), 0.75)


def test_sphere_octant_nodes_are_unit_vectors_in_the_positive_octant():
    W = surfaces.sphere_octant()
    np.testing.assert_allclose(np.linalg.norm(W, axis=-1), 1.0)
    assert np.all(W >= -1e-12)
    np.testing.assert_allclose(W[0, 2], [1.0, 0.0, 0.0], atol=1e-12)   # azimuth 0 on the equator
    np.testing.assert_allclose(W[2, 2], [0.0, 1.0, 0.0], atol=1e-12)


def test_annulus_and_4d_grid():
    W = toymaps.grid_4d(3)
    np.testing.assert_allclose(W[..., :2][1, 2], [0.5, 1.0])
    np.testing.assert_allclose(np.linalg.norm(W[..., 2:], axis=-1), 1.0 + W[..., 1])
    np.testing.assert_allclose(toymaps.annulus([0.0, 0.0]), [1.0, 0.0])


def test_swap_exchanges_outputs_only():
    W = toymaps.grid_4d(2)
    S = toymaps.swap_nodes(W, (0, 0), (1, 0))
    np.testing.assert_array_equal(S[..., :2], W[..., :2])
    np.testing.assert_array_equal(S[0, 0, 2:], W[1, 0, 2:])
    np.testing.assert_array_equal(S[1, 0, 2:], W[0, 0, 2:])


def test_twisted_cube_keeps_bottom_and_turns_top():
    c = toymaps.cube_corners_3d(np.pi / 2)
    np.testing.assert_allclose(c[0, 0, 0], [0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(c[0, 0, 1], [1, 0, 1], atol=1e-12)   # (0,0) turned by 90 deg
    model = PSOM(c, [np.array([0.0, 1.0])] * 3)
    np.testing.assert_allclose(model([1.0, 1.0, 1.0]), c[1, 1, 1], atol=1e-12)


def test_s_grid_scaling_is_about_the_centre():
    g = toymaps.s_grid(3, 1.9)
    np.testing.assert_allclose(g.min(0), [-0.45, -0.45])
    np.testing.assert_allclose(g.max(0), [1.45, 1.45])
