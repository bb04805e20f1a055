"""The C++ robot kernels (cpp/include/psom/robotics.hpp, psom._core.Robot*): forward
kinematics and Jacobian, the rigid-frame check, and the exact refinement against the
Robotics Toolbox's own ik_LM on the same starts."""

import warnings

import numpy as np
import pytest

rtb = pytest.importorskip("roboticstoolbox")

from psom import _core, robotics  # noqa: E402
from psom import _robotics_compiled as kernels  # noqa: E402

warnings.filterwarnings("ignore", message="multiple end-effectors")
TOL = 1e-9
RESIDUAL = robotics._residual_tol(TOL)


def odd_robot():
    """Joints about x, y and z, a flipped joint and a joint offset."""
    ET, lim = rtb.ET, [-2.5, 2.5]
    flipped, offset = ET.Ry(flip=True, qlim=lim), ET.Rz(qlim=lim)
    offset.offset = 0.4
    return rtb.Robot(ET.Rz(qlim=lim) * ET.tz(0.3) * flipped * ET.tx(0.4) * ET.Rx(qlim=lim)
                     * ET.tz(0.1) * offset * ET.tx(0.3) * ET.Ry(qlim=lim) * ET.tz(0.1)
                     * ET.Rx(qlim=lim) * ET.tx(0.1) * ET.Rz(qlim=lim) * ET.tz(0.05), name="odd")


ROBOTS = {"puma": rtb.models.DH.Puma560, "ur5": rtb.models.DH.UR5, "lbr": rtb.models.URDF.LBR,
          "puma_ets": rtb.models.ETS.Puma560,
          "panda_ets": rtb.models.ETS.Panda, "panda_mdh": rtb.models.DH.Panda, "odd": odd_robot}


def whole_chain(robot):
    """The robot's tables and C++ chain over all its joints (no fixed joint, no tool)."""
    found = robotics.Layout(robot.name, robot.n, tuple(range(robot.n)), {}, "pose", np.eye(4))
    tables = robotics._compiled_chain(robot, found)
    assert tables is not None
    return tables, kernels.chain(tables), robotics._chain(robot, {}, np.eye(4))


def problem(robot, count, seed, spread=0.3):
    """Goal frames of random in-limit configurations and starts near them."""
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(robot.qlim, dtype=float)
    q = rng.uniform(lo, hi, (count, robot.n))
    ets = robotics._chain(robot, {}, np.eye(4))
    goals = np.ascontiguousarray(ets.eval(q).reshape(-1, 4, 4))
    start = np.ascontiguousarray(np.clip(q + rng.normal(0.0, spread, q.shape), lo, hi))
    return goals, start, lo.copy(), hi.copy()


def solve(arm, goals, start, workers=1, max_iter=100):
    B, n = goals.shape[0], arm.robot_joints
    out = (np.empty((B, n)), np.empty(B, dtype=bool), np.empty(B, dtype=np.int64), np.empty(B),
           np.empty(B))
    arm.solve(goals, start, RESIDUAL, max_iter, TOL, *out, workers=workers)
    return out


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_forward_kinematics_and_jacobian(name):
    """The frame is the toolbox's fkine; the Jacobian's columns are central differences of
    the position and of the rotation (R' R^T = [w]x), to their truncation error."""
    robot = ROBOTS[name]()
    _, chain, ets = whole_chain(robot)
    rng = np.random.default_rng(3)
    h = 1e-6
    for q in rng.uniform(-np.pi, np.pi, (5, robot.n)):
        T, J = chain.forward(q)
        np.testing.assert_allclose(T, ets.eval(q), rtol=0, atol=1e-14)
        for j in range(robot.n):
            dq = np.zeros(robot.n)
            dq[j] = h
            Tp, _ = chain.forward(q + dq)
            Tm, _ = chain.forward(q - dq)
            dp = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
            W = (Tp[:3, :3] - Tm[:3, :3]) / (2 * h) @ T[:3, :3].T
            np.testing.assert_allclose(J[:3, j], dp, rtol=0, atol=1e-9)
            np.testing.assert_allclose(J[3:, j], [W[2, 1], W[0, 2], W[1, 0]], rtol=0, atol=1e-9)
        # and the toolbox's base-frame Jacobian, where it has one (the ETS)
        np.testing.assert_allclose(J, ets.jacob0(q), rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ["puma", "ur5", "puma_ets"])
@pytest.mark.parametrize("outputs", ["pose", "position"])
def test_refinement_is_the_toolbox_ik_lm(name, outputs):
    """From the same starts: the same iterations and successes as ETS.ik_LM ("chan"
    damping, joint limits), the answers equal to rounding. Pose goals on all six joints;
    position goals on joints 0, 1, 2 (the others fixed), the error mask of a position model."""
    robot = ROBOTS[name]()
    if outputs == "pose":
        tables, chain, ets = whole_chain(robot)
        joints, weights, mask = list(range(robot.n)), np.ones(6), None
    else:
        joints, fixed = [0, 1, 2], {3: 0.3, 4: -0.5, 5: 0.2}
        found = robotics.Layout(robot.name, 6, tuple(joints), fixed, "position", np.eye(4))
        tables = robotics._compiled_chain(robot, found)
        chain, ets = kernels.chain(tables), robotics._chain(robot, fixed, np.eye(4))
        weights = mask = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    rng = np.random.default_rng(5)
    lo, hi = np.asarray(robot.qlim, dtype=float)[:, joints]
    q_true = rng.uniform(lo, hi, (40, len(joints)))
    goals = np.ascontiguousarray(ets.eval(q_true).reshape(-1, 4, 4))
    start = np.ascontiguousarray(np.clip(q_true + rng.normal(0.0, 0.3, q_true.shape), lo, hi))
    arm = kernels.arm(chain, lo, hi, weights, 1.0, True, np.zeros(len(joints)),
                      np.arange(len(joints)))
    q, success, evaluations, position, angle = solve(arm, goals, start)
    assert success.mean() >= 0.8
    for b in range(len(goals)):
        sol = ets.ik_LM(goals[b], q0=start[b], ilimit=100, slimit=1, tol=RESIDUAL, mask=mask,
                        joint_limits=True)
        inside = bool(np.all((sol.q >= lo) & (sol.q <= hi)))
        pos, ang = robotics._frame_errors(ets.eval(sol.q).reshape(1, 4, 4), goals[b:b + 1])
        exact = pos[0] <= TOL and (mask is not None or ang[0] <= TOL)
        assert success[b] == bool(sol.success and inside and exact), b
        if success[b]:
            assert sol.iterations == evaluations[b]
            np.testing.assert_allclose(q[b], sol.q, rtol=0, atol=1e-12)


def test_constant_damping_is_the_toolbox_wampler_method():
    """A 7-joint Panda with "wampler" damping (the toolbox's method, k = 1e-4): the same
    iterations as ik_LM from the same starts where both solve (rounding grows along the
    self-motion of the redundant arm, so the answers agree to a looser tolerance)."""
    robot = rtb.models.ETS.Panda()
    _, chain, ets = whole_chain(robot)
    goals, start, lo, hi = problem(robot, 30, seed=6, spread=0.1)
    arm = kernels.arm(chain, lo, hi, np.ones(6), robotics.REDUNDANT_DAMPING, False,
                      np.zeros(robot.n), np.arange(robot.n))
    q, success, evaluations, position, angle = solve(arm, goals, start)
    assert success.mean() >= 0.8
    same = 0
    for b in np.flatnonzero(success):
        sol = ets.ik_LM(goals[b], q0=start[b], ilimit=100, slimit=1, tol=RESIDUAL,
                        joint_limits=True, method="wampler", k=robotics.REDUNDANT_DAMPING)
        if sol.success:
            same += sol.iterations == evaluations[b]
            np.testing.assert_allclose(ets.eval(q[b]), goals[b], rtol=0, atol=1e-8)
    assert same >= 0.8 * success.sum()


def _error_vector(T, G):
    """The toolbox's error vector (position, angle-axis of G_R T_R^T) in NumPy."""
    e = np.empty(6)
    e[:3] = G[:3, 3] - T[:3, 3]
    R = G[:3, :3] @ T[:3, :3].T
    skew = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    norm = np.linalg.norm(skew)
    e[3:] = np.arctan2(norm, np.trace(R) - 1.0) / norm * skew   # (no goal near a half turn)
    return e


def _redundant_reference(ets, goal, start, lo, hi, max_iter=100):
    """The row-space "chan" iteration with the limits as an active set, written out in NumPy
    from its definition: step J^T (J_free J_free^T + E I)^-1 e over the joints not held, a
    joint held where the step would carry it past its limit. (success, iterations, q)."""
    q = np.clip(start, lo, hi)
    for it in range(1, max_iter + 1):
        e = _error_vector(ets.eval(q), goal)
        E = 0.5 * e @ e
        if E < RESIDUAL:
            return bool(np.all((q >= lo) & (q <= hi))), it, q
        J = ets.jacob0(q)
        held = np.zeros(q.size, dtype=bool)
        for _ in range(q.size):
            Jf = J * ~held
            step = Jf.T @ np.linalg.solve(Jf @ Jf.T + E * np.eye(6), e)
            past = ~held & ((q + step < lo) | (q + step > hi))
            if not past.any():
                break
            held |= past
        q = q + np.where(held, 0.0, step)
    return False, max_iter, q


@pytest.mark.parametrize("name", ["panda_ets", "lbr"])
def test_redundant_refinement_is_the_row_space_step_with_held_limits(name):
    """A 7-joint arm refines with "chan" damping in the row space (psom/robotics.hpp,
    Damping) and holds joints at their limits: the same successes, iterations and answers
    (to rounding) as the NumPy reference of that iteration, from starts near the goals and
    on goals with a joint near its limit (where the active set acts)."""
    robot = rtb.models.ETS.Panda() if name == "panda_ets" else rtb.models.URDF.LBR()
    _, chain, ets = whole_chain(robot)
    goals, start, lo, hi = problem(robot, 40, seed=16, spread=0.3)
    rng = np.random.default_rng(17)
    near = rng.uniform(lo, hi, (20, robot.n))
    edge = rng.integers(0, robot.n, 20)
    near[np.arange(20), edge] = np.where(rng.random(20) < 0.5, lo[edge] + 0.02, hi[edge] - 0.02)
    goals = np.concatenate([goals, np.ascontiguousarray(ets.eval(near).reshape(-1, 4, 4))])
    start = np.ascontiguousarray(np.concatenate(
        [start, np.clip(near + rng.normal(0.0, 0.3, near.shape), lo, hi)]))
    arm = kernels.arm(chain, lo, hi, np.ones(6), 1.0, True, np.zeros(robot.n),
                      np.arange(robot.n))
    q, success, evaluations, position, angle = solve(arm, goals, start)
    assert success.mean() >= 0.9
    same = 0
    for b in range(len(goals)):
        ok, iterations, q_ref = _redundant_reference(ets, goals[b], start[b], lo, hi)
        assert success[b] == ok, b
        if ok:
            same += iterations == evaluations[b]
            np.testing.assert_allclose(q[b], q_ref, rtol=0, atol=1e-7)
    assert same >= 0.95 * success.sum()


def test_redundant_refinement_converges_near_a_singularity():
    """The failures of the former constant damping ("wampler", k = 1e-4) on a 7-joint LBR:
    goals with the elbow nearly straight (q3 ~ 0, J's smallest singular value ~ 1e-2), where
    constant damping converges only linearly; the row-space "chan" step converges."""
    robot = rtb.models.URDF.LBR()
    _, chain, ets = whole_chain(robot)
    rng = np.random.default_rng(18)
    lo, hi = np.asarray(robot.qlim, dtype=float)
    q = rng.uniform(0.5 * lo, 0.5 * hi, (40, robot.n))
    q[:, 3] = rng.uniform(-0.03, 0.03, 40)
    goals = np.ascontiguousarray(ets.eval(q).reshape(-1, 4, 4))
    start = np.ascontiguousarray(np.clip(q + rng.normal(0.0, 0.2, q.shape), lo, hi))
    rates = {}
    for proportional, k in ((True, 1.0), (False, robotics.REDUNDANT_DAMPING)):
        arm = kernels.arm(chain, lo, hi, np.ones(6), k, proportional, np.zeros(robot.n),
                          np.arange(robot.n))
        rates[proportional] = solve(arm, goals, start)[1].mean()
    assert rates[True] >= 0.8 and rates[False] <= 0.5, rates


def test_solve_is_the_same_bits_in_any_batch_and_with_threads():
    robot = rtb.models.DH.UR5()
    _, chain, _ = whole_chain(robot)
    goals, start, lo, hi = problem(robot, 64, seed=7)
    arm = kernels.arm(chain, lo, hi, np.ones(6), 1.0, True, np.zeros(robot.n), np.arange(robot.n))
    one = solve(arm, goals, start)
    two = solve(arm, goals, start, workers=3)
    alone = [solve(arm, goals[b:b + 1], start[b:b + 1]) for b in (0, 17, 63)]
    for a, b in zip(one, two):
        np.testing.assert_array_equal(a, b)
    for i, b in enumerate((0, 17, 63)):
        for whole, single in zip(one, alone[i]):
            np.testing.assert_array_equal(whole[b], single[0])


def test_no_iterations_reports_the_clipped_start():
    robot = rtb.models.DH.Puma560()
    _, chain, ets = whole_chain(robot)
    goals, start, lo, hi = problem(robot, 5, seed=8)
    start[0, 0] = hi[0] + 1.0                                   # clipped into the limits
    arm = kernels.arm(chain, lo, hi, np.ones(6), 1.0, True, np.zeros(robot.n), np.arange(robot.n))
    q, success, evaluations, position, angle = solve(arm, goals, start, max_iter=0)
    clipped = np.clip(start, lo, hi)
    np.testing.assert_array_equal(q, clipped)
    assert not success.any() and not evaluations.any()
    frames = ets.eval(clipped).reshape(-1, 4, 4)
    np.testing.assert_allclose(position, np.linalg.norm(frames[:, :3, 3] - goals[:, :3, 3],
                                                        axis=1), rtol=0, atol=1e-15)


def test_fixed_joints_fill_the_template():
    """An arm over joints 0, 2, 4 of a 6-joint robot writes its answers into those columns
    of the whole-robot configuration and leaves the fixed ones."""
    robot = rtb.models.DH.UR5()
    fixed = {1: -1.0, 3: -1.2, 5: 0.4}
    found = robotics.Layout(robot.name, 6, (0, 2, 4), fixed, "position", np.eye(4))
    tables = robotics._compiled_chain(robot, found)
    template = found.configuration(np.full(3, np.nan))
    lo, hi = np.asarray(robot.qlim, dtype=float)[:, [0, 2, 4]]
    arm = kernels.arm(kernels.chain(tables), lo, hi, np.array([1.0, 1, 1, 0, 0, 0]), 1.0, True,
                      template, np.array([0, 2, 4]))
    q_true = np.array([0.3, 1.1, -0.5])
    goal = robot.fkine(found.configuration(q_true)).A[None]
    q, success, _, position, _ = solve(arm, goal, np.ascontiguousarray((q_true + 0.1)[None]))
    assert success[0] and position[0] <= TOL
    np.testing.assert_array_equal(q[0, [1, 3, 5]], [-1.0, -1.2, 0.4])


def test_dh_chains_are_the_toolbox_kinematics():
    """standard_dh (the toolbox's RevoluteDH) and modified_dh (RevoluteMDH), base and tool
    included: a C++ program builds the chain from the DH table alone."""
    rng = np.random.default_rng(9)
    for robot, build in ((rtb.models.DH.Puma560(), _core.RobotChain.standard_dh),
                         (rtb.models.DH.UR5(), _core.RobotChain.standard_dh),
                         (rtb.models.DH.Panda(), _core.RobotChain.modified_dh)):
        links = robot.links
        chain = build(np.array([L.a for L in links]), np.array([L.d for L in links]),
                      np.array([L.alpha for L in links]), np.array([L.offset for L in links]),
                      np.ascontiguousarray(robot.base.A), np.ascontiguousarray(robot.tool.A))
        for q in rng.uniform(-np.pi, np.pi, (4, robot.n)):
            np.testing.assert_allclose(chain.forward(q)[0], robot.fkine(q).A, rtol=0,
                                       atol=1e-14)


def test_rigid_check_refuses_what_the_numpy_check_refuses():
    """Frames perturbed around the tolerance, reflected, with a bad bottom row or NaN:
    the C++ check and psom.robotics' NumPy check agree on every one."""
    rng = np.random.default_rng(10)
    goals, _, _, _ = problem(rtb.models.DH.UR5(), 400, seed=11)
    frames = goals.copy()
    kind = rng.integers(0, 5, len(frames))
    for b, k in enumerate(kind):
        r, c = rng.integers(0, 3, 2)
        size = robotics.RIGID_TOL * rng.uniform(0.3, 3.0)
        if k == 0:
            frames[b, r, c] += size                         # the rotation off orthonormal
        elif k == 1:
            frames[b, 3, rng.integers(0, 4)] += size        # the bottom row
        elif k == 2:
            frames[b, :3, c] *= -1.0                        # a reflection
        elif k == 3:
            frames[b, r, rng.integers(0, 4)] = [np.nan, np.inf][b % 2]
    for b in range(len(frames)):
        one = frames[b:b + 1]
        try:
            robotics._check_rigid(one, "T")
            expected = True
        except Exception:
            expected = False
        assert kernels.rigid(one, robotics.RIGID_TOL) == expected, (b, kind[b])
    bad = [b for b in range(len(frames)) if not kernels.rigid(frames[b:b + 1], robotics.RIGID_TOL)]
    assert 0 < len(bad) < len(frames)
    assert _core.robotics_first_non_rigid(frames, robotics.RIGID_TOL) == bad[0]
    assert _core.robotics_first_non_rigid(goals, robotics.RIGID_TOL) == -1


def test_bad_tables_raise_value_errors():
    eye = np.eye(4)[None].repeat(2, axis=0)
    with pytest.raises(ValueError, match="axis code of joint 0"):
        _core.RobotChain(eye, np.array([3]), np.array([1.0]))
    with pytest.raises(ValueError, match="sign of joint 0"):
        _core.RobotChain(eye, np.array([0]), np.array([0.5]))
    with pytest.raises(ValueError, match="shape"):
        _core.RobotChain(eye, np.array([0, 1]), np.array([1.0, 1.0]))
    nan = eye.copy()
    nan[1, 0, 3] = np.nan
    with pytest.raises(ValueError, match="constant transform 1"):
        _core.RobotChain(nan, np.array([0]), np.array([1.0]))
    chain = _core.RobotChain(eye, np.array([0]), np.array([1.0]))
    with pytest.raises(ValueError, match="lower <= upper"):
        kernels.arm(chain, np.array([1.0]), np.array([0.0]), np.ones(6), 1.0, True, np.zeros(1),
                    np.arange(1))
    with pytest.raises(ValueError, match="outside the configuration"):
        kernels.arm(chain, np.array([0.0]), np.array([1.0]), np.ones(6), 1.0, True, np.zeros(1),
                    np.array([1]))
    with pytest.raises(ValueError, match="weights"):
        kernels.arm(chain, np.array([0.0]), np.array([1.0]), -np.ones(6), 1.0, True, np.zeros(1),
                    np.arange(1))


def test_ik_is_the_same_bits_in_any_batch_and_with_threads():
    """RobotIK (the PSOM completion and the refinement in one C++ call): a target's row is
    the same bits alone, in a batch, and with the batch split over threads."""
    robot = rtb.models.DH.UR5()
    model = robotics.from_robot(robot, 3, ranges=np.radians(
        [[-45, 45], [-135, -45], [45, 135], [-135, -45], [-135, -45], [-45, 45]]))
    rng = np.random.default_rng(12)
    q = rng.uniform(model.domain[:, 0], model.domain[:, 1], (40, 6))
    goals = np.ascontiguousarray(robot.ets().eval(q).reshape(-1, 4, 4))
    robotics.ik(model, robot, goals[0])
    solver = robotics._plan(model, robot, None).solvers[True][1]

    def run(frames, workers):
        out = np.empty((1 if frames.ndim == 2 else len(frames), solver.row_width))
        assert solver.run(frames, robotics.RIGID_TOL, RESIDUAL, 100, TOL, out, workers) == -1
        return out

    one = run(goals, 1)
    assert one[:, solver.width + 6 + 2].mean() >= 0.9           # refined successes
    np.testing.assert_array_equal(run(goals, 3), one)
    for b in (0, 21, 39):
        np.testing.assert_array_equal(run(goals[b:b + 1], 1)[0], one[b])
        np.testing.assert_array_equal(run(goals[b], 1)[0], one[b])      # one (4, 4) frame
    W, n = solver.width, 6
    for b in (0, 21):                       # run_one: the same row, its scalars as a tuple
        row = np.empty((1, solver.row_width))
        answer = solver.run_one(goals[b], robotics.RIGID_TOL, RESIDUAL, 100, TOL, row)
        np.testing.assert_array_equal(row[0], one[b])
        tail = one[b, W + n:]    # errors, success, evaluations, fate, attempts, seed, steps
        assert answer == (tail[0], tail[1], bool(tail[2]), int(tail[7] + tail[3]), int(tail[4]),
                          int(tail[6]), int(tail[5]))
        assert tail[6] == one[b, W - 1] and tail[7] == one[b, W - 5]   # the search's stats
    assert solver.run_one(np.diag([2.0, 1.0, 1.0, 1.0]), robotics.RIGID_TOL, RESIDUAL, 100, TOL,
                          np.empty((1, solver.row_width))) is None
    bad = goals.copy()
    bad[5, 0, 0] = 2.0
    out = np.zeros((len(bad), solver.row_width))
    assert solver.run(bad, robotics.RIGID_TOL, RESIDUAL, 100, TOL, out, 2) == 5
    assert not out.any()                                        # nothing done
    result = robotics.ik(model, robot, goals)
    np.testing.assert_array_equal(result.q, one[:, solver.width:solver.width + 6])


def test_outputs_are_never_silently_converted():
    """An output array of the wrong dtype or layout raises instead of receiving a converted
    copy that would take the answers and be dropped; inputs are converted."""
    robot = rtb.models.DH.UR5()
    _, chain, _ = whole_chain(robot)
    goals, start, lo, hi = problem(robot, 4, seed=13)
    arm = kernels.arm(chain, lo, hi, np.ones(6), 1.0, True, np.zeros(6), np.arange(6))
    q, success, evaluations, position, angle = solve(arm, goals, start)
    strided = np.ascontiguousarray(np.repeat(start, 2, axis=0))[::2]
    again = solve(arm, goals, strided)
    np.testing.assert_array_equal(again[0], q)
    for bad in ({"position": np.empty(8)[::2]}, {"evaluations": np.empty(4, dtype=np.int32)},
                {"q": np.asfortranarray(np.empty((4, 6)))}):
        outs = {"q": np.empty((4, 6)), "success": np.empty(4, dtype=bool),
                "evaluations": np.empty(4, dtype=np.int64), "position": np.empty(4),
                "angle": np.empty(4)} | bad
        with pytest.raises(TypeError):
            arm.solve(goals, start, RESIDUAL, 100, TOL, outs["q"], outs["success"],
                      outs["evaluations"], outs["position"], outs["angle"])


def test_ik_refines_flipped_offset_and_x_y_joints_exactly():
    """The robot whose joints turn about x, y and z, one flipped and one with an offset
    (which the toolbox's compiled ik_LM refuses): the C++ chain is its exact kinematics,
    and ik's refinement on it reaches the goals."""
    robot = odd_robot()
    model = robotics.from_robot(robot, 3, joints=range(6), ranges=[[-0.4, 0.4]] * 6, fixed=[0.2])
    plan = robotics._plan(model, robot, None)
    assert plan.arm is not None
    np.testing.assert_array_equal(plan.tables[1], [2, 1, 0, 2, 1, 0])
    np.testing.assert_array_equal(plan.tables[2], [1, -1, 1, 1, 1, 1])
    rng = np.random.default_rng(14)
    q_model = rng.uniform(model.domain[:, 0], model.domain[:, 1], (50, 6))
    layout = robotics.layout(model)
    T = robot.ets().eval(layout.configuration(q_model)).reshape(-1, 4, 4)
    r = robotics.ik(model, robot, T)
    assert r.success.mean() >= 0.98
    assert r.position_error[r.success].max() <= TOL
    assert r.orientation_error[r.success].max() <= TOL
    np.testing.assert_allclose(robot.ets().eval(r.q).reshape(-1, 4, 4)[r.success], T[r.success],
                               rtol=0, atol=1e-8)


def test_one_thread_workspace_serves_solvers_of_any_size():
    """Single targets of two models of different sizes, alternated on one thread (whose
    workspace the core keeps and fits to each solver): each answer is its batch row's."""
    robot = rtb.models.DH.UR5()
    big = robotics.from_robot(robot, 3)
    small = robotics.from_robot(robot, 2, joints=[0, 1, 2], outputs="position")
    rng = np.random.default_rng(15)
    q = rng.uniform(-1.0, 1.0, (6, 6))
    goals = np.ascontiguousarray(robot.ets().eval(q).reshape(-1, 4, 4))
    batch = {id(m): robotics.ik(m, robot, goals) for m in (big, small)}
    for b in range(len(goals)):
        for m in (small, big, small):
            one = robotics.ik(m, robot, goals[b])
            np.testing.assert_array_equal(one.q, batch[id(m)].q[b])
            assert one.iterations == batch[id(m)].iterations[b]
            assert one.position_error == batch[id(m)].position_error[b]
