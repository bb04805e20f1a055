import numpy as np

from psom.tasks import finger


def test_straight_finger_and_link_lengths():
    np.testing.assert_allclose(finger.forward([0.0, 0.0, 0.0]), [0.0, sum(finger.LINKS), 0.0],
                               atol=1e-12)
    # Full adduction with curled distal joints: l1 down, l2 back, l3 up.
    l1, l2, l3 = finger.LINKS
    np.testing.assert_allclose(finger.forward([0.0, 90.0, 90.0]), [0.0, -l2, -l1 + l3],
                               atol=1e-9)


def test_banana_tip_point_singularity():
    # At theta4 = 90, theta5 = 0 the sideways angle theta3 no longer moves the tip ...
    tips = finger.forward(np.c_[np.linspace(-15, 15, 7), np.full(7, 90.0), np.zeros(7)])
    assert np.ptp(tips, axis=0).max() < 1e-9
    # ... so the Jacobian loses rank there, while it has full rank in the interior.
    def jac(t, h=1e-5):
        t = np.asarray(t, float)
        return np.stack([(finger.forward(t + h * e) - finger.forward(t - h * e)) / (2 * h)
                         for e in np.eye(3)], axis=1)
    assert np.linalg.svd(jac([0.0, 90.0, 0.0]), compute_uv=False)[-1] < 1e-6
    assert np.linalg.svd(jac([0.0, 45.0, 45.0]), compute_uv=False)[-1] > 0.1


def test_pistons_start_at_zero_and_grow_monotonically():
    lo = finger.RANGES[:, 0]
    np.testing.assert_allclose(finger.pistons(lo), 0.0, atol=1e-12)
    t = np.linspace(finger.RANGES[:, 0], finger.RANGES[:, 1], 20)
    assert np.all(np.diff(finger.pistons(t), axis=0) > 0)


def test_embedding_and_workspace_length():
    x = finger.embedding([[5.0, 30.0, 40.0]])
    assert x.shape == (1, 9) and len(finger.NAMES) == 9
    assert 140 < finger.workspace_length() < 180
