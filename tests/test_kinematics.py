"""Forward kinematics of DH chains and the Puma 560 parameter sets."""

import json
from pathlib import Path

import numpy as np
import pytest

from psom.errors import NonFiniteError, PSOMError, ShapeError
from psom.kinematics import PUMA_BOOK_RANGES_DEG, DHChain, puma560

REFERENCE = json.loads((Path(__file__).parent / "data" / "puma560_fk_reference.json").read_text())
VARIANT = {"fgl": "fgl", "corke_puma560": "corke"}


def _random_angles(rng, n):
    lo, hi = np.radians(PUMA_BOOK_RANGES_DEG).T
    return lo + (hi - lo) * rng.random((n, 6))


@pytest.mark.parametrize("model", sorted(VARIANT))
@pytest.mark.parametrize("tool_lz", [0.0, 0.2])
def test_fk_matches_toolbox_reference(model, tool_lz):
    cases = [c for c in REFERENCE["cases"] if c["model"] == model and c["tool_lz"] == tool_lz]
    assert len(cases) == 20
    q = np.array([c["q"] for c in cases])
    T = puma560(VARIANT[model], tool_lz=tool_lz).fk(q)
    np.testing.assert_allclose(T, np.array([c["T"] for c in cases]), atol=1e-12)


def test_reference_uses_the_fgl_set_and_book_ranges():
    fgl = puma560("fgl")
    np.testing.assert_array_equal(fgl.a, REFERENCE["fgl_dh"]["a"])
    np.testing.assert_array_equal(fgl.d, REFERENCE["fgl_dh"]["d"])
    np.testing.assert_allclose(np.degrees(fgl.alpha), REFERENCE["fgl_dh"]["alpha_deg"])
    np.testing.assert_array_equal(PUMA_BOOK_RANGES_DEG, REFERENCE["book_joint_ranges_deg"])


def test_batch_shapes_and_agreement_with_single_calls():
    arm = puma560(tool_lz=0.1)
    q = _random_angles(np.random.default_rng(0), 12).reshape(3, 4, 6)
    T = arm.fk(q)
    assert T.shape == (3, 4, 4, 4)
    np.testing.assert_allclose(T[2, 1], arm.fk(q[2, 1]), atol=1e-15)
    R = T[..., :3, :3]
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_array_equal(T[..., 3, :], np.broadcast_to([0, 0, 0, 1.0], (3, 4, 4)))


def test_pose_and_embedding_layout():
    arm = puma560()
    q = _random_angles(np.random.default_rng(1), 5)
    T = arm.fk(q)
    pose = arm.pose(q)
    np.testing.assert_allclose(pose[:, :3], T[:, :3, 3])
    np.testing.assert_allclose(pose[:, 3:6], T[:, :3, 2])   # approach a
    np.testing.assert_allclose(pose[:, 6:9], T[:, :3, 0])   # normal n
    x15 = arm.embedding(q)
    assert x15.shape == (5, 15)
    np.testing.assert_array_equal(x15[:, :6], q)
    np.testing.assert_allclose(x15[:, 6:], pose)
    x9 = arm.embedding(q, orientation=False)
    np.testing.assert_allclose(x9, np.concatenate([q, arm.position(q)], axis=1))


def test_tool_moves_along_the_approach_vector():
    q = _random_angles(np.random.default_rng(2), 7)
    bare, tool = puma560(), puma560(tool_lz=0.2)
    np.testing.assert_allclose(tool.position(q) - bare.position(q), 0.2 * bare.pose(q)[:, 3:6],
                               atol=1e-14)
    np.testing.assert_allclose(tool.fk(q)[:, :3, :3], bare.fk(q)[:, :3, :3])
    np.testing.assert_allclose(bare.with_tool(0.2).fk(q), tool.fk(q))


def test_frames_chain_up_to_the_tool():
    arm = puma560(tool_lz=0.05)
    q = _random_angles(np.random.default_rng(3), 4)
    F = arm.frames(q)
    assert F.shape == (4, 8, 4, 4)
    np.testing.assert_array_equal(F[:, 0], np.broadcast_to(np.eye(4), (4, 4, 4)))
    np.testing.assert_allclose(F[:, -1], arm.fk(q))
    # Spherical wrist: frames 4 to 6 share their origin, the wrist centre.
    np.testing.assert_allclose(F[:, 6, :3, 3], F[:, 4, :3, 3], atol=1e-15)


def test_planar_two_link_arm():
    arm = DHChain(a=[1.0, 0.5], d=[0.0, 0.0], alpha=[0.0, 0.0], offset=[0.0, np.pi / 2])
    np.testing.assert_allclose(arm.position([np.pi / 2, -np.pi / 2]), [0.0, 1.5, 0.0],
                               atol=1e-15)


def test_bad_input():
    arm = puma560()
    with pytest.raises(ShapeError, match=r"\(\.\.\., 6\)"):
        arm.fk(np.zeros(5))
    with pytest.raises(ShapeError):
        arm.fk(0.0)
    with pytest.raises(NonFiniteError):
        arm.fk([0, 0, np.nan, 0, 0, 0])
    with pytest.raises(ShapeError, match="d must have shape"):
        DHChain(a=[0, 1], d=[0], alpha=[0, 0])
    with pytest.raises(ShapeError):
        DHChain(a=[], d=[], alpha=[])
    with pytest.raises(NonFiniteError):
        DHChain(a=[0, np.inf], d=[0, 0], alpha=[0, 0])
    with pytest.raises(NonFiniteError):
        DHChain(a=[0], d=[0], alpha=[0], tool_lz=np.nan)
    with pytest.raises(PSOMError, match="unknown Puma 560 variant"):
        puma560("stanford")


def _toolbox_check(robot, arm, q):
    T_ref = np.array([robot.fkine(qi).A for qi in q])
    np.testing.assert_allclose(arm.fk(q), T_ref, atol=1e-12)


@pytest.mark.parametrize("tool_lz", [0.0, 0.2])
def test_against_roboticstoolbox_dhrobot(tool_lz):
    rtb = pytest.importorskip("roboticstoolbox")
    from spatialmath import SE3

    arm = puma560("fgl", tool_lz=tool_lz)
    links = [rtb.RevoluteDH(a=a, d=d, alpha=al) for a, d, al in zip(arm.a, arm.d, arm.alpha)]
    robot = rtb.DHRobot(links, tool=SE3.Tz(tool_lz))
    _toolbox_check(robot, arm, _random_angles(np.random.default_rng(4), 10))


def test_against_roboticstoolbox_puma560():
    rtb = pytest.importorskip("roboticstoolbox")
    from spatialmath import SE3

    robot = rtb.models.DH.Puma560()
    q = _random_angles(np.random.default_rng(5), 10)
    _toolbox_check(robot, puma560("corke"), q)
    robot.tool = SE3.Tz(0.2)
    _toolbox_check(robot, puma560("corke", tool_lz=0.2), q)
