"""psom.robotics: learned inverse kinematics of Robotics Toolbox robots, refined exactly."""

import importlib
import re
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

rtb = pytest.importorskip("roboticstoolbox")
from spatialmath import SE3  # noqa: E402

import psom  # noqa: E402
from psom import robotics  # noqa: E402
from psom.errors import NonFiniteError, PSOMError, ShapeError  # noqa: E402
from psom.kinematics import PUMA_BOOK_RANGES_DEG, pose_vectors, puma560  # noqa: E402
from psom.tasks import puma  # noqa: E402

warnings.filterwarnings("ignore", message="multiple end-effectors")
UR5_RANGES = np.radians([[-45, 45], [-135, -45], [45, 135], [-135, -45], [-135, -45], [-45, 45]])
PANDA_RANGES = np.radians([[-45, 45], [-45, 45], [-45, 45], [-135, -45], [-45, 45], [45, 135],
                           [0, 90]])


def targets(model, robot, n, seed=0):
    """Goal frames of joint angles drawn uniformly in the model's ranges."""
    layout = robotics.layout(model)
    q_model = np.random.default_rng(seed).uniform(model.domain[:, 0], model.domain[:, 1],
                                                  (n, model.m))
    return robot.ets().eval(layout.configuration(q_model)).reshape(-1, 4, 4), q_model


@pytest.fixture(scope="module")
def ur5():
    robot = rtb.models.DH.UR5()
    return robot, robotics.from_robot(robot, 3, ranges=UR5_RANGES)


def test_import_without_the_toolbox_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "roboticstoolbox", None)
    monkeypatch.delitem(sys.modules, "psom.robotics")
    with pytest.raises(ImportError, match=re.escape("pip install 'psom[robotics]'")):
        importlib.import_module("psom.robotics")
    monkeypatch.undo()
    importlib.import_module("psom.robotics")


@pytest.mark.parametrize("make", [rtb.models.DH.UR5, rtb.models.DH.Panda, rtb.models.ETS.Panda,
                                  rtb.models.URDF.Panda, rtb.models.ETS.Puma560])
def test_nodes_hold_the_robots_own_pose_vectors(make):
    """Standard DH, modified DH (DH Panda), ETS and URDF robots: the samples are the fkine."""
    robot = make()
    joints = list(range(min(robot.n, 6)))
    fixed = [0.3] * (robot.n - len(joints))
    model = robotics.from_robot(robot, 2, joints=joints, fixed=fixed, outputs="pose")
    assert model.names == tuple(f"q{j}" for j in joints) + (
        "x", "y", "z", "ax", "ay", "az", "nx", "ny", "nz")
    flat = model.weights.reshape(-1, model.d)
    q = np.zeros((flat.shape[0], robot.n))
    q[:, joints] = flat[:, :len(joints)]
    q[:, len(joints):] = 0.3
    T = np.array(robot.fkine(q).A)
    np.testing.assert_allclose(flat[:, len(joints):9 + len(joints)],
                               np.concatenate([T[:, :3, 3], T[:, :3, 2], T[:, :3, 0]], axis=1),
                               atol=1e-12)
    np.testing.assert_allclose(model.domain, robot.qlim.T[joints])


def test_layout_survives_save_and_load(tmp_path, ur5):
    robot = ur5[0]
    model = robotics.from_robot(robot, 2, joints=[0, 2, 1], fixed=[0.1, -0.2, 0.3],
                                outputs="position", tool=SE3.Tz(0.1))
    back = psom.load(psom.save(model, tmp_path / "ur5.npz"))
    a, b = robotics.layout(model), robotics.layout(back)
    assert (b.joints, b.fixed, b.outputs, b.n) == ((0, 2, 1), {3: 0.1, 4: -0.2, 5: 0.3},
                                                   "position", 6)
    np.testing.assert_array_equal(a.tool, b.tool)
    T = robot.fkine([0.2, -1.0, 1.2, 0.1, -0.2, 0.3]).A @ SE3.Tz(0.1).A
    r = robotics.ik(back, robot, T)
    assert r.success and r.position_error <= 1e-9
    np.testing.assert_allclose(r.q[3:], [0.1, -0.2, 0.3])


def test_refined_ik_is_exact_and_inside_the_limits(ur5):
    robot, model = ur5
    T, _ = targets(model, robot, 300)
    r = robotics.ik(model, robot, T)
    qlim = robot.qlim
    assert r.q.shape == (300, 6)
    assert r.success.mean() >= 0.998
    assert r.position_error[r.success].max() <= 1e-9
    assert r.orientation_error[r.success].max() <= 1e-9
    assert np.all((r.q >= qlim[0]) & (r.q <= qlim[1]))
    plain = robotics.ik(model, robot, T, refine=False)
    # The PSOM alone: cm-level answers from 729 samples, refined to exact in a few steps.
    assert 1e-4 < np.median(plain.position_error) < 0.05
    # Each reports its own search's status (the seed's): the refinement starts from a search
    # of SEED_STEPS steps to the coarser step tolerance SEED_XTOL.
    X = np.full((len(T), model.d), np.nan)
    X[:, 6:] = pose_vectors(T)
    seeding = dict(xtol=robotics.SEED_XTOL, max_iter=robotics.SEED_STEPS)
    for result, options in ((r, seeding), (plain, {})):
        np.testing.assert_array_equal(
            result.seed_status, model.complete(X, bounds=robot.qlim.T, **options).status)
    # the refined fate is the answer's own
    np.testing.assert_array_equal(r.status == psom.Status.MATCHED, r.success)


@pytest.mark.slow  # every goal form against the toolbox's own ik: about 25 s
def test_single_target_forms(ur5):
    robot, model = ur5
    T, _ = targets(model, robot, 1, seed=3)
    for goal in (T[0], SE3(T[0]), T[0].tolist()):
        r = robotics.ik(model, robot, goal)
        assert r.q.shape == (6,) and np.ndim(r.success) == 0 and bool(r.success)
        # the single form's fields are those of the batch of one, status a Status
        one = robotics.ik(model, robot, T[:1])
        np.testing.assert_array_equal(r.q, one.q[0])
        assert (r.iterations, r.position_error) == (one.iterations[0], one.position_error[0])
        assert isinstance(r.seed_status, psom.Status) and r.seed_status == r.completion.status
        assert r.status == psom.Status.MATCHED and r.attempts == one.attempts[0]
        np.testing.assert_array_equal(r.completion.x, one.completion.x[0])
    batch = robotics.ik(model, robot, SE3(np.stack([T[0], T[0]])))
    assert batch.q.shape == (2, 6)
    np.testing.assert_array_equal(batch.q[0], batch.q[1])      # repeatable


def own_errors(robot, q, T):
    """Position and rotation errors of configurations q (N, n) against frames T, by the
    toolbox's own forward kinematics (not psom's chain)."""
    frames = robot.ets().eval(q).reshape(-1, 4, 4)
    position = np.linalg.norm(frames[:, :3, 3] - T[:, :3, 3], axis=1)
    R = np.swapaxes(T[:, :3, :3], 1, 2) @ frames[:, :3, :3]
    skew = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], 1)
    return position, np.arctan2(0.5 * np.linalg.norm(skew, axis=1),
                                0.5 * (np.trace(R, axis1=1, axis2=2) - 1.0))


def check_fate(robot, r, T, bounds=None):
    """status / success describe the returned q on the exact model."""
    lo, hi = robot.qlim if bounds is None else np.asarray(bounds).T
    inside = np.all((r.q >= lo - 1e-12) & (r.q <= hi + 1e-12), axis=1)
    assert inside.all()                                  # every answer inside the limits
    position, angle = own_errors(robot, r.q, T)
    exact = (position <= 1e-9 + 1e-15) & (angle <= 1e-9 + 1e-15)    # to rounding
    np.testing.assert_array_equal(r.success, r.status == psom.Status.MATCHED)
    assert np.all(exact[r.success])
    assert not np.any((position[~r.success] <= 1e-9 - 1e-15) & (angle[~r.success] <= 1e-9 - 1e-15))
    np.testing.assert_allclose(r.position_error, position, rtol=0, atol=1e-12)
    np.testing.assert_allclose(r.orientation_error, angle, rtol=0, atol=1e-12)


@pytest.mark.parametrize("make", [rtb.models.DH.UR5, rtb.models.DH.Puma560])
def test_the_fate_is_the_answers_not_the_seeds(make):
    """Issue 23: elbow-down poses were `success` with `status` NEAREST (the seed's fate);
    targets with a joint just past the model's range MATCHED but 1 cm off. Now the status is
    the returned q's own, measured here by the toolbox's forward kinematics."""
    robot = make()
    lo, hi = robot.qlim
    mid, half = 0.5 * (lo + hi), 0.25 * (hi - lo)
    ranges = np.stack([mid - half, mid + half], axis=1)
    ranges[1:3] = np.sort(np.stack([mid[1:3], mid[1:3] + np.sign(hi[1:3]) * 2 * half[1:3]], 1))
    model = robotics.from_robot(robot, 3, ranges=ranges)
    rng = np.random.default_rng(4)
    ets = robot.ets()
    q = rng.uniform(ranges[:, 0], ranges[:, 1], (200, robot.n))
    q[:, 2] = np.clip(2 * mid[2] - q[:, 2], lo[2], hi[2])     # the other elbow
    T = np.ascontiguousarray(ets.eval(q).reshape(-1, 4, 4))
    r = robotics.ik(model, robot, T)
    check_fate(robot, r, T)
    assert r.success.mean() >= 0.99
    # the seeds there are not exact, so their searches end anywhere
    assert np.any(r.seed_status[r.success] != psom.Status.MATCHED)
    # a joint just past the model's range (inside the robot's limits)
    q = rng.uniform(ranges[:, 0], ranges[:, 1], (200, robot.n))
    j = rng.integers(0, robot.n, 200)
    q[np.arange(200), j] = np.minimum(ranges[j, 1] + 0.2, hi[j])
    T = np.ascontiguousarray(ets.eval(q).reshape(-1, 4, 4))
    for attempts in (1, robotics.ATTEMPTS):
        r = robotics.ik(model, robot, T, attempts=attempts)
        check_fate(robot, r, T)
        assert np.all(r.attempts <= attempts)
    assert r.success.mean() >= 0.99


@pytest.mark.parametrize("make", [rtb.models.DH.UR5, rtb.models.ETS.Panda])
def test_out_of_reach_targets_are_nearest_inside_the_limits(make):
    """Goals beyond the arm's reach: never a success, NEAREST (a local minimum of the
    error) for almost all, and the answer is the nearest point the refinements found
    inside the limits: closer than the PSOM's own answer."""
    robot = make()
    lo, hi = robot.qlim
    rng = np.random.default_rng(8)
    model = robotics.from_robot(robot, 3, joints=range(6), fixed=[0.5] if robot.n == 7 else None)
    q = rng.uniform(lo, hi, (100, robot.n))
    if robot.n == 7:
        q[:, 6] = 0.5
    T = np.ascontiguousarray(robot.ets().eval(q).reshape(-1, 4, 4))
    reach = np.linalg.norm(T[:, :3, 3], axis=1).max()
    direction = T[:, :3, 3] / np.linalg.norm(T[:, :3, 3], axis=1, keepdims=True)
    T[:, :3, 3] = direction * 2.0 * reach                # twice as far as any sample
    r = robotics.ik(model, robot, T)
    check_fate(robot, r, T)
    assert not r.success.any()
    assert np.mean(r.status == psom.Status.NEAREST) >= 0.9
    assert np.all(r.attempts == robotics.ATTEMPTS)
    first = robotics.ik(model, robot, T, attempts=1)
    assert np.all(first.attempts == 1) and not first.success.any()
    score = r.position_error ** 2 + r.orientation_error ** 2
    assert np.all(score <= first.position_error ** 2 + first.orientation_error ** 2 + 1e-12)


def test_unreachable_target_is_never_a_plain_success(ur5):
    robot, model = ur5
    far = np.eye(4)
    far[:3, 3] = [3.0, 0.0, 0.0]                         # 3 m away: out of the UR5's reach
    r = robotics.ik(model, robot, far, refine=False)
    assert not r.success and r.status != psom.Status.MATCHED
    assert not robotics.ik(model, robot, far).success


def test_user_bounds_narrow_the_joint_limits(ur5):
    robot, model = ur5
    T, q = targets(model, robot, 40, seed=4)
    bounds = np.array(UR5_RANGES)
    r = robotics.ik(model, robot, T, bounds=bounds)
    assert np.all((r.q >= bounds[:, 0] - 1e-12) & (r.q <= bounds[:, 1] + 1e-12))
    assert r.success.mean() >= 0.95


@pytest.mark.parametrize("make", [rtb.models.DH.UR5, rtb.models.DH.Puma560])
def test_warm_start_answers_from_q0_on_its_branch(make):
    """q0 near the answer (2 degrees off, a control loop's previous answer): the refinement
    from q0 answers alone (no PSOM search: seed_status -1) on q0's branch. q0 on the other
    elbow: a success that jumped is not taken before the PSOM was asked."""
    robot = make()
    lo, hi = robot.qlim
    model = robotics.from_robot(robot, 3)
    rng = np.random.default_rng(21)
    q = rng.uniform(lo + 0.1, hi - 0.1, (100, robot.n))
    T = np.ascontiguousarray(robot.ets().eval(q).reshape(-1, 4, 4))
    q0 = q + np.radians(2.0) * rng.choice([-1.0, 1.0], q.shape)
    r = robotics.ik(model, robot, T, q0=q0)
    check_fate(robot, r, T)
    assert r.success.all() and np.all(r.attempts == 1) and np.all(r.seed_status == -1)
    np.testing.assert_allclose(r.q, q, atol=1e-6)        # q0's branch: the drawn solution
    for b in (0, 57):                                   # single targets: the same answers
        one = robotics.ik(model, robot, T[b], q0=q0[b])
        np.testing.assert_array_equal(one.q, r.q[b])
        assert one.seed_status is None and one.status == psom.Status.MATCHED
    far = q.copy()
    far[:, 2] = np.clip(-q[:, 2], lo[2], hi[2])          # the other elbow, the same wrist
    r = robotics.ik(model, robot, T, q0=far)
    check_fate(robot, r, T)
    assert r.success.mean() >= 0.99
    jumped = np.abs(r.q - far).max(axis=1) > robotics.WARM_JUMP
    assert jumped.any()
    assert np.all(r.seed_status[jumped] >= 0)           # the PSOM was asked there


def test_per_call_bounds_need_no_new_plan(ur5):
    """bounds change per call without a new prepared plan; answers inside them; the robot's
    own limits as bounds give the answers of no bounds; bad ones raise typed errors."""
    robot, model = ur5
    T, _ = targets(model, robot, 40, seed=6)
    free = robotics.ik(model, robot, T)
    plans = dict(robotics._PLANS)
    same = robotics.ik(model, robot, T, bounds=robot.qlim.T)
    np.testing.assert_array_equal(free.q, same.q)
    for shift in (0.0, 0.05, 0.1):
        bounds = np.array(UR5_RANGES) + [[-shift, shift]]
        r = robotics.ik(model, robot, T, bounds=bounds)
        check_fate(robot, r, T, bounds)
        assert r.success.mean() >= 0.95
        one = robotics.ik(model, robot, T[3], bounds=bounds)
        np.testing.assert_array_equal(one.q, r.q[3])
    assert robotics._PLANS == plans                      # no plan made for bounds
    bad = np.array(UR5_RANGES)
    for value, error in ((np.nan, NonFiniteError), (9.0, PSOMError)):
        b = bad.copy()
        b[2, 1] = value
        for goal in (T, T[0]):
            with pytest.raises(error, match="bounds"):
                robotics.ik(model, robot, goal, bounds=b)
    with pytest.raises(PSOMError, match="lo < hi"):
        robotics.ik(model, robot, T[0], bounds=bad[:, ::-1])
    with pytest.raises(ShapeError, match="bounds"):
        robotics.ik(model, robot, T[0], bounds=bad[:3])
    with pytest.raises(NonFiniteError, match="q0"):
        robotics.ik(model, robot, T[0], q0=np.full(6, np.nan))
    with pytest.raises(NonFiniteError, match="q0"):
        robotics.ik(model, robot, T[:2], q0=np.full((2, 6), np.inf))
    with pytest.raises(ShapeError, match="q0"):
        robotics.ik(model, robot, T[:2], q0=np.zeros((3, 6)))
    with pytest.raises(PSOMError, match="attempts"):
        robotics.ik(model, robot, T[0], attempts=0)


@pytest.mark.parametrize("make, q_mid", [
    (rtb.models.DH.UR5, [0.2, -1.0, 1.2, -1.5, -1.5, 0.3]),
    (rtb.models.DH.Puma560, [0.3, 0.5, -2.4, 0.2, 0.7, 0.4]),
])
def test_a_six_joint_path_follows_one_branch_with_warm_starts(make, q_mid):
    """ik_path of a non-redundant arm: one C++ call, each step warm-started from the last
    (the PSOM only for the first): exact, on one branch, each step the answer of `ik` with
    q0 = the previous answer. The model covers a working range around the path's start (one
    branch; over the full limits the PSOM's first answer may lie on any branch, some of
    which meet a wrist singularity along this path)."""
    robot = make()
    lo, hi = robot.qlim
    model = robotics.from_robot(robot, 3, ranges=np.stack(
        [np.maximum(lo, np.array(q_mid) - 0.6), np.minimum(hi, np.array(q_mid) + 0.6)], 1))
    T0 = robot.fkine(q_mid)
    u = np.linspace(0.0, 1.0, 120)
    path = np.stack([(T0 * SE3.Trans(0.1 * np.cos(2 * np.pi * v) - 0.1,
                                     0.1 * np.sin(2 * np.pi * v),
                                     0.03 * np.sin(4 * np.pi * v))).A for v in u])
    r = robotics.ik_path(model, robot, path)
    check_fate(robot, r, path)
    assert r.success.all()
    assert np.abs(np.diff(r.q, axis=0)).max() < 0.05          # no branch flip
    assert r.seed_status[0] >= 0 and np.all(r.seed_status[1:] == -1)
    for b in (1, 60, 119):
        step = robotics.ik(model, robot, path[b], q0=r.q[b - 1])
        np.testing.assert_array_equal(step.q, r.q[b])
    # from a given start on the other elbow: that branch is kept
    first = robotics.ik(model, robot, path[0])
    other = robotics.ik(model, robot, path[0], q0=first.q * [1, 1, -1, 1, 1, 1], attempts=1)
    if other.success and np.abs(other.q - first.q).max() > 1.0:
        r2 = robotics.ik_path(model, robot, path, q_start=other.q)
        assert r2.success.all() and np.abs(r2.q[0] - other.q).max() < 0.05


ANALYTIC_CONFIGS = ("lun", "lud", "lfn", "lfd", "run", "rud", "rfn", "rfd")


def _turns(a, b):
    """Joint-wise distance modulo whole turns."""
    return np.abs((a - b + np.pi) % (2 * np.pi) - np.pi)


def test_workspace_finds_the_analytic_puma_solutions():
    """Issue 23's target: solutions="all" on a workspace finds >= 99 % of the toolbox's
    analytic Puma 560 solutions (ikine_a, up to 8 configurations) that lie inside the joint
    limits, each exact and inside the limits, sorted by distance to q0."""
    puma = rtb.models.DH.Puma560()
    ws = robotics.workspace(puma)
    lo, hi = puma.qlim
    rng = np.random.default_rng(31)
    q = rng.uniform(lo, hi, (120, 6))
    T = np.ascontiguousarray(puma.ets().eval(q).reshape(-1, 4, 4))
    every = robotics.ik(ws, puma, T, solutions="all", q0=q)
    total = hit = 0
    for b in range(len(T)):
        found = every[b]
        assert found.ndim == 2 and found.shape[1] == 6 and len(found) >= 1
        assert np.all((found >= lo - 1e-12) & (found <= hi + 1e-12))
        position, angle = own_errors(puma, found, np.repeat(T[b:b + 1], len(found), 0))
        assert position.max() <= 1e-9 and angle.max() <= 1e-9
        distance = np.linalg.norm(found - q[b], axis=1)
        assert np.all(np.diff(distance) >= 0)                     # sorted by distance to q0
        apart = np.abs(found[:, None] - found[None]).max(axis=2)
        assert np.all(apart[~np.eye(len(found), dtype=bool)] > robotics.DISTINCT)
        for config in ANALYTIC_CONFIGS:
            sol = puma.ikine_a(T[b], config=config)
            if not sol.success:
                continue
            qa = np.asarray(sol.q)
            inside = all(np.any((qa[j] + 2 * np.pi * np.arange(-2, 3) >= lo[j]) &
                                (qa[j] + 2 * np.pi * np.arange(-2, 3) <= hi[j])) for j in range(6))
            if not inside or np.abs(puma.fkine(qa).A - T[b]).max() > 1e-6:
                continue
            total += 1
            hit += bool(np.any(np.all(_turns(found, qa) < 1e-6, axis=1)))
    assert total > 500
    assert hit / total >= 0.99, (hit, total)
    one = robotics.ik(ws, puma, T[0], solutions="all")
    assert one.ndim == 2 and len(one) == len(every[0])


@pytest.mark.parametrize("make", [rtb.models.DH.Puma560, rtb.models.DH.UR5, rtb.models.DH.KR5,
                                  rtb.models.DH.IRB140, rtb.models.DH.Panda,
                                  rtb.models.URDF.LBR])
@pytest.mark.parametrize("kind", ["workspace", "from_robot"])
def test_workspace_solves_the_whole_joint_range(make, kind, tmp_path):
    """Targets drawn over the full joint limits, on 6- and 7-joint arms: success >= 99.9 %
    (at most 1 of 1000; each checked by the toolbox's kinematics), with a workspace and with a
    plain 3^n model over the limits (its fallback: nearest nodes, then random restarts). Before
    the redundant arms' row-space refinement with held limits and the random restarts, the
    7-joint Panda and LBR workspaces missed 0.4-0.9 % (limits, the LBR's straight elbow). The
    workspace saves and loads like a model (the same answers)."""
    robot = make()
    ws = robotics.workspace(robot) if kind == "workspace" else robotics.from_robot(robot, 3)
    lo, hi = robot.qlim
    q = np.random.default_rng(32).uniform(lo, hi, (1000, robot.n))
    T = np.ascontiguousarray(robot.ets().eval(q).reshape(-1, 4, 4))
    r = robotics.ik(ws, robot, T)
    check_fate(robot, r, T)
    assert r.success.mean() >= 0.999
    if kind != "workspace" or robot.n != 6:
        return
    psom.save(ws, tmp_path / "ws.psom")
    back = psom.load(tmp_path / "ws.psom")
    again = robotics.ik(back, robot, T[:100])
    np.testing.assert_array_equal(again.q, r.q[:100])
    assert back.metadata == ws.metadata


def test_random_restarts_are_the_same_for_a_goal_in_any_batch():
    """The fallback's random restarts (after NEAREST_FIRST nearest seeds) are drawn from a
    generator seeded by the goal itself: a target that needs them gets the same answer alone
    and in a batch (on the batch's threads) or a batch of other targets."""
    robot = rtb.models.DH.Puma560()
    model = robotics.from_robot(robot, 3)
    lo, hi = robot.qlim
    q = np.random.default_rng(33).uniform(lo, hi, (1000, 6))
    T = np.ascontiguousarray(robot.ets().eval(q).reshape(-1, 4, 4))
    batch = robotics.ik(model, robot, T)
    deep = np.flatnonzero(batch.attempts > 6)
    assert len(deep) >= 3 and batch.success[deep].all()
    for b in deep[:5]:
        alone = robotics.ik(model, robot, T[b])
        np.testing.assert_array_equal(alone.q, batch.q[b])
        assert alone.attempts == batch.attempts[b]
    again = robotics.ik(model, robot, T[deep])
    np.testing.assert_array_equal(again.q, batch.q[deep])


def test_workspace_bad_input():
    puma = rtb.models.DH.Puma560()
    with pytest.raises(PSOMError, match="seeds"):
        robotics.workspace(puma, seeds=0)
    ws = robotics.workspace(puma, seeds=2)
    with pytest.raises(PSOMError, match="solutions"):
        robotics.ik(ws, puma, np.eye(4), solutions="every")


def test_six_of_seven_joints_keep_the_fixed_joint():
    robot = rtb.models.ETS.Panda()
    model = robotics.from_robot(robot, 3, joints=range(6), ranges=PANDA_RANGES[:6], fixed=[0.7])
    T, _ = targets(model, robot, 100, seed=5)
    r = robotics.ik(model, robot, T)
    assert r.success.mean() >= 0.99
    np.testing.assert_array_equal(r.q[:, 6], 0.7)
    assert r.position_error[r.success].max() <= 1e-9


def test_table_8_2_through_from_robot_equals_the_task_layer():
    """The book's set-up built from a toolbox DHRobot with the FGL parameters: same rows.

    Chebyshev sampling: the bounded grid has samples of equal pose at theta5 = 0, whose
    exact ties in the start-node choice fall either way with the last bit of a target.
    """
    ranges = np.radians(PUMA_BOOK_RANGES_DEG)
    q = puma.puma_problem(6).sample_angles(50, np.random.default_rng(82))
    for lz, spacing in ((0.0, "chebyshev"), (200.0, "chebyshev")):
        # Limits far outside the book's ranges: the search box is the domain + margin alone.
        robot = robotics.dh_robot(puma560("fgl", tool_lz=lz / 1000.0),
                                  qlim=np.tile([[-2 * np.pi], [2 * np.pi]], 6))
        model = robotics.from_robot(robot, 3, ranges=ranges, spacing=spacing)
        old, problem = puma.inverse_6dof_problem(3, spacing, tool_lz=lz)
        X = problem.queries(q)
        expected = problem.deviations(problem.angles(old.complete(X).x), X)
        r = robotics.ik(model, robot, np.array(robot.fkine(q).A), refine=False)
        got = problem.deviations(r.q, X)
        for key in ("position", "approach", "normal"):
            np.testing.assert_allclose(np.linalg.norm(got[key], axis=1).mean(),
                                       np.linalg.norm(expected[key], axis=1).mean(), rtol=1e-6)
        np.testing.assert_allclose(r.position_error * 1000.0,
                                   np.linalg.norm(expected["position"], axis=1), atol=1e-6)


def test_redundant_arm_moves_smoothly_along_a_path():
    """All 7 Panda joints in the model: one consistent solution along the path, in one C++
    call: each step `ik` warm-started from the last exact answer (the PSOM only for the
    first), exact and inside the limits, moving less per step than the modulated PSOM search
    (``refine=False``)."""
    robot = rtb.models.DH.Panda()
    model = robotics.from_robot(robot, 3, ranges=PANDA_RANGES)
    T0 = robot.fkine(PANDA_RANGES.mean(axis=1))
    t = np.linspace(0.0, 1.0, 60)
    path = np.stack([(T0 * SE3.Trans(0.15 * np.cos(2 * np.pi * u) - 0.15,
                                     0.15 * np.sin(2 * np.pi * u),
                                     0.05 * np.sin(4 * np.pi * u))).A for u in t])
    r = robotics.ik_path(model, robot, path)
    assert r.success.all()
    ok = np.flatnonzero(r.success[:-1] & r.success[1:])
    jumps = np.abs(np.diff(r.q, axis=0))[ok].max(axis=1)
    step = np.linalg.norm(np.diff(path[:, :3, 3], axis=0), axis=1).max()   # about 2 cm
    cold = np.array([robot.ets().ik_LM(T).q for T in path])
    cold_jump = np.abs(np.diff(cold, axis=0)).max()
    # No branch flip: every joint moves by less than 10x the step in metres (radians).
    assert jumps.max() < 10 * step < cold_jump
    check_fate(robot, r, path)
    assert r.seed_status[0] >= 0 and np.all(r.seed_status[1:] == -1)
    for b in (1, 30, 59):
        np.testing.assert_array_equal(robotics.ik(model, robot, path[b], q0=r.q[b - 1]).q, r.q[b])
    # the least-norm warm steps move the joints less than the modulated search's steps
    modulated = robotics.ik_path(model, robot, path, refine=False)
    both = np.flatnonzero(modulated.success[:-1] & modulated.success[1:])
    assert len(both) > 40
    assert jumps.max() < np.abs(np.diff(modulated.q, axis=0))[both].max()


@pytest.mark.parametrize("call, error, match", [
    (lambda m, r: robotics.from_robot("puma", 3), PSOMError, "robot must be"),
    (lambda m, r: robotics.ik(m, "puma", np.eye(4)), PSOMError, "robot must be"),
    (lambda m, r: robotics.from_robot(r, 2, joints=[0, 6]), ShapeError, "joints"),
    (lambda m, r: robotics.from_robot(r, 2, joints=[1, 1]), ShapeError, "repeat"),
    (lambda m, r: robotics.from_robot(r, 2, joints=[0], ranges=[[-9.0, 0.0]]), PSOMError,
     "ranges row 0"),
    (lambda m, r: robotics.from_robot(r, 2, joints=[0, 1], fixed=[0.0]), ShapeError, "fixed"),
    (lambda m, r: robotics.from_robot(r, 2, outputs="angles"), PSOMError, "outputs"),
    (lambda m, r: robotics.ik(m, r, np.diag([2.0, 1.0, 1.0, 1.0])), PSOMError,
     "T\\[0\\] is not a rigid"),
    (lambda m, r: robotics.ik(m, r, np.full((4, 4), np.nan)), NonFiniteError, "T holds NaN"),
    (lambda m, r: robotics.ik(m, r, np.eye(3)), ShapeError, "T must have shape"),
    (lambda m, r: robotics.ik(m, rtb.models.DH.Panda(), np.eye(4)), PSOMError, "6 joints"),
    (lambda m, r: robotics.ik(psom.PSOM([[0.0, 1.0], [1.0, 2.0]]), r, np.eye(4)), PSOMError,
     "from_robot"),
    (lambda m, r: robotics.ik(m, r, np.eye(4), tol=0.0), PSOMError, "tol"),
    (lambda m, r: robotics.ik(m, r, np.eye(4), bounds=[[0, 1]]), ShapeError, "bounds"),
])
@pytest.mark.parametrize("compiled", [True, False])
def test_bad_input_raises_typed_errors(ur5, monkeypatch, compiled, call, error, match):
    if not compiled:
        monkeypatch.setattr(robotics, "_compiled_module", lambda: None)
    robot, model = ur5
    with pytest.raises(error, match=match):
        call(model, robot)


def test_flipped_joints_offsets_and_x_y_axes_refine_exactly():
    """An ETS arm with joints about x, y and z, a flipped joint and a joint offset (which
    the toolbox's compiled ik_LM refuses): the compiled chain is its exact kinematics."""
    ET, lim = rtb.ET, [-2.5, 2.5]
    flipped, offset = ET.Ry(flip=True, qlim=lim), ET.Rz(qlim=lim)
    offset.offset = 0.4
    robot = rtb.Robot(ET.Rz(qlim=lim) * ET.tz(0.3) * flipped * ET.tx(0.4) * ET.Rx(qlim=lim)
                      * ET.tz(0.1) * offset * ET.tx(0.3) * ET.Ry(qlim=lim) * ET.tz(0.1)
                      * ET.Rx(qlim=lim) * ET.tx(0.1) * ET.Rz(qlim=lim) * ET.tz(0.05), name="odd")
    model = robotics.from_robot(robot, 3, joints=range(6), ranges=[[-0.4, 0.4]] * 6, fixed=[0.2])
    tables = robotics._plan(model, robot, None).tables
    assert tables is not None
    np.testing.assert_array_equal(tables[1], [2, 1, 0, 2, 1, 0])        # axis codes z y x ...
    np.testing.assert_array_equal(tables[2], [1, -1, 1, 1, 1, 1])
    T, _ = targets(model, robot, 50, seed=11)
    r = robotics.ik(model, robot, T)
    assert r.success.mean() >= 0.98
    assert r.position_error[r.success].max() <= 1e-9
    assert r.orientation_error[r.success].max() <= 1e-9
    np.testing.assert_allclose(robot.ets().eval(r.q).reshape(-1, 4, 4)[r.success], T[r.success],
                               atol=1e-8)


@pytest.mark.parametrize("compiled", [True, False])
def test_goal_frames_are_checked_to_be_rigid(monkeypatch, compiled, ur5):
    """The compiled screen and the NumPy check accept and reject the same frames, and so
    does ik (whose compiled call screens float64 arrays itself)."""
    if not compiled:
        monkeypatch.setattr(robotics, "_compiled_module", lambda: None)
    good = SE3.Rx(0.3).A @ SE3.Trans(0.1, 0.2, 0.3).A
    reflected = good.copy()
    reflected[:3, 0] *= -1.0
    robotics._rigid(np.stack([good] * 3), "T")
    for entry, value, error in (((0, 1), 5e-7, None), ((0, 1), 2e-6, PSOMError),
                                ((3, 2), 2e-6, PSOMError), ((1, 3), np.nan, NonFiniteError),
                                (None, reflected, PSOMError)):
        frames = np.stack([good] * 3)
        if entry is None:
            frames[2] = value
        else:
            frames[(2, *entry)] += value
        if error is None:
            robotics._rigid(frames, "T")
            assert len(robotics.ik(ur5[1], ur5[0], frames, refine=False)) == 3
        else:
            for check in (lambda T=frames: robotics._rigid(T, "T"),
                          lambda T=frames: robotics.ik(ur5[1], ur5[0], T)):
                with pytest.raises(error, match=r"T\[2\] is not|transform 2"):
                    check()


def test_ik_searches_as_the_models_own_completion(ur5):
    """The cached prepared Mapping answers as model.complete with the joint limits does."""
    robot, model = ur5
    T, _ = targets(model, robot, 60, seed=8)
    T[0, :3, 3] = [3.0, 0.0, 0.0]                       # out of reach: an honest non-match
    plain = robotics.ik(model, robot, T, refine=False)
    X = np.full((len(T), model.d), np.nan)
    X[:, 6:] = np.concatenate([T[:, :3, 3], T[:, :3, 2], T[:, :3, 0]], axis=1)
    expected = model.complete(X, bounds=robot.qlim.T)
    np.testing.assert_array_equal(plain.status, expected.status)
    np.testing.assert_array_equal(plain.completion.x, expected.x)
    np.testing.assert_array_equal(plain.q, np.clip(expected.x[:, :6], *robot.qlim))
    one = robotics.ik(model, robot, T[1], refine=False)
    assert one.status == expected.status[1] and isinstance(one.status, psom.Status)
    # alone or in a batch: the same search, to rounding (the compiled engine's blocks)
    np.testing.assert_allclose(one.q, plain.q[1], rtol=0, atol=1e-12)


def test_prepared_calls_are_kept_for_a_few_models_only(ur5):
    robot, model = ur5
    T, _ = targets(model, robot, 1, seed=9)
    for _ in range(robotics.PLANS_KEPT + 2):
        other = robotics.from_robot(robot, 2, joints=[0, 1, 2], outputs="position")
        robotics.ik(other, robot, T[0])
    assert len(robotics._PLANS) == robotics.PLANS_KEPT


@pytest.mark.parametrize("make, joints, outputs", [
    (rtb.models.DH.UR5, range(6), "pose"),
    (rtb.models.DH.Panda, range(6), "pose"),            # modified DH, a fixed joint
    (rtb.models.URDF.Panda, [0, 1, 3], "position"),     # a position mask, fixed joints between
    (rtb.models.ETS.Puma560, [2, 0, 1], "position"),    # model axes out of robot order
])
def test_compiled_refinement_agrees_with_the_toolbox_solver(monkeypatch, make, joints, outputs):
    """The compiled solve runs the toolbox's ik_LM iteration on the same kinematics: the
    same iterations, successes and answers (to rounding) as the toolbox path."""
    robot = make()
    joints = list(joints)
    limits = robot.qlim.T[joints]
    half = 0.1 * (limits[:, 1] - limits[:, 0])
    ranges = np.stack([limits.mean(axis=1) - half, limits.mean(axis=1) + half], axis=1)
    model = robotics.from_robot(robot, 3, joints=joints, ranges=ranges, outputs=outputs)
    T, _ = targets(model, robot, 60, seed=10)
    assert robotics._plan(model, robot, None).tables is not None
    fast = robotics.ik(model, robot, T, attempts=1)    # the PSOM's answer only
    fallback = robotics.ik(model, robot, T)
    plain = robotics.ik(model, robot, T, refine=False)
    monkeypatch.setattr(robotics, "_compiled_module", lambda: None)
    slow = robotics.ik(model, robot, T)
    slow_plain = robotics.ik(model, robot, T, refine=False)
    assert fast.success.mean() >= 0.95
    np.testing.assert_array_equal(fast.success, slow.success)
    ok = fast.success
    # (a solve that runs out of iterations: ik_LM counts one more than it made)
    np.testing.assert_array_equal(fast.iterations[ok], slow.iterations[ok])
    np.testing.assert_allclose(fast.q[ok], slow.q[ok], atol=1e-9)
    np.testing.assert_allclose(fast.position_error[ok], slow.position_error[ok], atol=1e-12)
    # a failure's answer is the refinement's nearest point inside the limits: never worse
    # than the start the toolbox path returns
    assert np.all(fast.position_error[~ok] <= slow.position_error[~ok] + 1e-12)
    # the fallback keeps every first-attempt answer and adds its own successes
    assert np.all(fallback.success[ok]) and np.all(fallback.attempts[ok] == 1)
    np.testing.assert_array_equal(fallback.q[ok], fast.q[ok])
    assert np.all(fallback.attempts[~ok] > 1)
    np.testing.assert_allclose(plain.position_error, slow_plain.position_error, atol=1e-12)
    np.testing.assert_allclose(plain.orientation_error, slow_plain.orientation_error, atol=1e-9)
    np.testing.assert_array_equal(plain.success, slow_plain.success)


def test_dh_robot_matches_the_psom_chain():
    chain = puma560("fgl", tool_lz=0.2)
    robot = robotics.dh_robot(chain)
    q = np.random.default_rng(1).uniform(-np.pi, np.pi, (20, 6))
    np.testing.assert_allclose(robot.fkine(q).A, chain.fk(q), atol=1e-12)


def test_docs_page_runs():
    page = (Path(__file__).resolve().parents[1] / "docs" / "robotics.md").read_text()
    ns: dict = {}
    for code in re.findall(r"```python\n(.*?)```", page, flags=re.S):
        exec(compile(code, "robotics.md", "exec"), ns)
    assert ns["result"].success.all()


def test_workspace_docs_page_runs():
    page = (Path(__file__).resolve().parents[1] / "docs" / "robotics-workspace.md").read_text()
    ns: dict = {}
    for code in re.findall(r"```python\n(.*?)```", page, flags=re.S):
        exec(compile(code, "robotics-workspace.md", "exec"), ns)
    assert ns["best"].success and ns["result"].success and len(ns["every"]) >= 4
    assert len(ns["ax"].lines) == len(ns["every"])  # one chain per solution
    import matplotlib.pyplot as plt

    plt.close("all")


def test_a_repeated_single_target_call_keeps_every_check(ur5):
    """The control loop's call (one (4, 4) goal to a model and robot seen before) reuses
    the prepared solver: it answers as the batch does, follows new weights, and every bad
    goal, q0, bounds or option still raises its typed error."""
    robot, _ = ur5
    model = robotics.from_robot(robot, 3, ranges=UR5_RANGES)  # its own: it learns below
    T, _ = targets(model, robot, 6, seed=9)
    batch = robotics.ik(model, robot, T)
    plain = robotics.ik(model, robot, T, refine=False)
    for b in range(3):  # the first call prepares, the later ones reuse it
        one = robotics.ik(model, robot, T[b])
        np.testing.assert_array_equal(one.q, batch.q[b])
        assert one.success == batch.success[b] and one.status == batch.status[b]
        np.testing.assert_array_equal(robotics.ik(model, robot, T[b], refine=False).q,
                                      plain.q[b])
    assert robotics.ik(model, robot, T[0], q0=batch.q[0]).attempts == 1  # the warm start
    with pytest.raises(PSOMError, match="T\\[0\\] is not a rigid"):
        robotics.ik(model, robot, np.diag([2.0, 1.0, 1.0, 1.0]))
    with pytest.raises(NonFiniteError, match="T holds NaN"):
        robotics.ik(model, robot, np.full((4, 4), np.nan))
    with pytest.raises(NonFiniteError, match="q0"):
        robotics.ik(model, robot, T[0], q0=np.full(6, np.nan))
    bad = np.array(UR5_RANGES)
    bad[2, 1] = 9.0
    with pytest.raises(PSOMError, match="bounds"):
        robotics.ik(model, robot, T[0], bounds=bad)
    with pytest.raises(ShapeError, match="bounds"):
        robotics.ik(model, robot, T[0], bounds=bad[:3])
    for options, match in (({"tol": 0.0}, "tol"), ({"max_iter": 0}, "max_iter"),
                           ({"attempts": 0}, "attempts"), ({"refine": 1}, "refine")):
        with pytest.raises(PSOMError, match=match):
            robotics.ik(model, robot, T[0], **options)
    # new weights: the next single call prepares anew (the PSOM's own answer moves)
    before = robotics.ik(model, robot, T[0], refine=False).q
    X = model.weights.reshape(-1, model.d)
    model.adapt(X + 0.01 * np.abs(X).max(axis=0), rate=0.5)
    after = robotics.ik(model, robot, T[0], refine=False).q
    assert not np.array_equal(after, before)
    np.testing.assert_array_equal(after, robotics.ik(model, robot, T[:1], refine=False).q[0])
