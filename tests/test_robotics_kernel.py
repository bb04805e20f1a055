"""psom.robotics on a kernel manifold: from_robot(..., manifold="kernel") seeds the exact IK
refinement as a lattice PSOM does, with answers whose fate is their own."""

import warnings

import numpy as np
import pytest

rtb = pytest.importorskip("roboticstoolbox")

import psom  # noqa: E402
from psom import KernelPSOM, Status, robotics  # noqa: E402
from psom.errors import OptionError  # noqa: E402
from test_robotics import own_errors  # noqa: E402

warnings.filterwarnings("ignore", message="multiple end-effectors")


@pytest.mark.parametrize("make", [rtb.models.DH.UR5, rtb.models.DH.Puma560])
def test_a_kernel_model_seeds_the_exact_refinement_on_every_reachable_target(make, tmp_path):
    """Reachable targets (joint angles drawn in the model's ranges, the middle half of the
    limits): every one refined to an exact solution, MATCHED exactly where the toolbox's own
    kinematics says so; the kernel's unrefined answers carry their own fates too, and the
    model saves and loads for `ik`."""
    robot = make()
    lo, hi = robot.qlim
    mid, half = 0.5 * (lo + hi), 0.25 * (hi - lo)
    ranges = np.stack([mid - half, mid + half], axis=1)
    # 3 samples on the arm's joints, 2 on the wrist's: 216 samples (a quick fit)
    model = robotics.from_robot(robot, [3, 3, 3, 2, 2, 2], ranges=ranges, manifold="kernel")
    assert isinstance(model, KernelPSOM) and model.centres.shape == (216, 6)
    q = np.random.default_rng(3).uniform(ranges[:, 0], ranges[:, 1], (200, 6))
    T = np.ascontiguousarray(robot.ets().eval(q).reshape(-1, 4, 4))
    r = robotics.ik(model, robot, T)
    position, angle = own_errors(robot, r.q, T)
    assert r.success.all()
    np.testing.assert_array_equal(r.status, Status.MATCHED)
    assert np.all((position <= 1e-9) & (angle <= 1e-9))
    assert np.all((r.q >= lo - 1e-12) & (r.q <= hi + 1e-12))
    np.testing.assert_allclose(r.position_error, position, rtol=0, atol=1e-12)
    # the kernel's own answers (no refinement, the seeds): their fates are their own too
    # (MATCHED only where the search's residual is within the tolerance; from 216 samples
    # most are not, as the lattice's are not)
    seeds = robotics.ik(model, robot, T, refine=False)
    np.testing.assert_array_equal(seeds.success, seeds.status == Status.MATCHED)
    completion = seeds.completion
    matched = completion.status == Status.MATCHED
    assert np.all(completion.residual[matched] <= psom.SearchOptions().residual_tol)
    p_seed, _ = own_errors(robot, seeds.q, T)
    np.testing.assert_allclose(seeds.position_error, p_seed, rtol=0, atol=1e-12)
    # saved and loaded: the same kernel model, the same answers
    back = psom.load(psom.save(model, tmp_path / "kernel_ik.npz"))
    assert isinstance(back, KernelPSOM)
    again = robotics.ik(back, robot, T[:20])
    np.testing.assert_allclose(again.q, r.q[:20], rtol=0, atol=1e-9)


def test_from_robot_names_a_bad_manifold():
    with pytest.raises(OptionError, match="manifold"):
        robotics.from_robot(rtb.models.DH.UR5(), 2, manifold="rbf")
