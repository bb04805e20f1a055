"""Learned IK (psom.robotics) against the Robotics Toolbox's exact solver, side by side.

Three robots, 1000 goal frames each from joint angles drawn uniformly in the model's
working ranges (every target reachable inside the joint limits):

* Puma 560: the book's arm (Fu, Gonzalez & Lee DH parameters, as a toolbox DHRobot), the
  book's joint ranges (Sect. 8.2), joint limits 30 degrees beyond them;
* UR5 (6 of 6 joints, the toolbox's DH model);
* Panda (6 of 7 joints, the toolbox's modified-DH model, joint 6 fixed at 0.7 rad).

Each robot gets a 3^6 and a 4^6 Chebyshev PSOM in the pose space (position, approach,
normal): 729 samples suffice for the refined answer, 4096 give the better answer alone.
Methods: the PSOM alone (``ik(refine=False)``), PSOM + refine (``ik``: its PSOM search takes
``SEED_STEPS`` step(s), enough to start the exact solve), the toolbox's
``ETS.ik_LM`` from a cold start (its defaults: random restarts, up to 100 searches) and
``ik_LM`` started from the PSOM's answer. Success: position error <= 1e-9 m, orientation
error <= 1e-9 rad, every joint inside its limit (the PSOM alone: its status MATCHED).
Times: per single target (one call per target, best of REPEATS over SINGLE targets) and
per target of one batch call over all 1000, the methods' repeats interleaved so that a
change of the machine's load hits them alike. Ratios printed against ik_LM cold. ``ik``
runs its PSOM search and the exact refinement in one call into psom's C++ core
(``psom/robotics.hpp``); "ik_LM from the PSOM" is the refinement by the toolbox's solver
instead (PSOM alone plus one ik_LM call per target). The last lines repeat the issue's
figure: single-target refined ``ik`` over the toolbox's cold ``ik_LM``, per robot and shape.

Run: python benchmarks/bench_robotics.py [--targets N] [shape ...]   (default: 1000; 3 4)
     python benchmarks/bench_robotics.py --workspace [--targets N]   (the whole-workspace
     table, `workspace_table`: default 300 targets per robot)
"""

from __future__ import annotations

import sys
import time
import warnings

import numpy as np
import roboticstoolbox as rtb

from psom.kinematics import PUMA_BOOK_RANGES_DEG, puma560
from psom.robotics import SEED_STEPS, dh_robot, from_robot, ik, layout

N_TARGETS = 1000
SINGLE = 200
REPEATS = 15  # best of: the shared machines here vary 2-3x in load within a second
SHAPES = (3, 4)
TOL = 1e-9
#: (robot, shape, refined single / cold single, the two times in us) of every bench run
SUMMARY: list = []


def robots():
    book = np.radians(PUMA_BOOK_RANGES_DEG)
    margin = np.radians(30.0)
    puma = dh_robot(puma560("fgl"), qlim=np.stack([book[:, 0] - margin, book[:, 1] + margin]),
                    name="Puma 560 (FGL)")
    yield "Puma 560 (book ranges)", puma, dict(ranges=book)
    ur5_ranges = np.radians([[-45, 45], [-135, -45], [45, 135], [-135, -45], [-135, -45],
                             [-45, 45]])
    yield "UR5, 6 of 6", rtb.models.DH.UR5(), dict(ranges=ur5_ranges)
    panda_ranges = np.radians([[-45, 45], [-45, 45], [-45, 45], [-135, -45], [-45, 45],
                               [45, 135]])
    yield "Panda, 6 of 7", rtb.models.DH.Panda(), dict(joints=range(6), ranges=panda_ranges,
                                                       fixed=[0.7])


def best_times(runs: dict, repeats=REPEATS) -> dict:
    """Best wall time of each callable, the repeats of all of them interleaved."""
    best = dict.fromkeys(runs, np.inf)
    for _ in range(repeats):
        for name, run in runs.items():
            t0 = time.perf_counter()
            run()
            best[name] = min(best[name], time.perf_counter() - t0)
    return best


def frame_errors(chain, q, T):
    F = chain.eval(np.ascontiguousarray(q)).reshape(-1, 4, 4)
    pos = np.linalg.norm(F[:, :3, 3] - T[:, :3, 3], axis=1)
    R = np.swapaxes(T[:, :3, :3], 1, 2) @ F[:, :3, :3]
    skew = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], 1)
    ang = np.arctan2(0.5 * np.linalg.norm(skew, axis=1), 0.5 * (np.trace(R, axis1=1, axis2=2) - 1))
    return pos, ang


def report(label, success, pos, ang, single_us, batch_us, cold_single_us, cold_batch_us):
    print(f"  {label:22s} success {100 * success.mean():6.2f} %  pos err median "
          f"{np.median(pos):8.2e} max {pos.max():8.2e} m  orient max {ang.max():8.2e} rad  "
          f"single {single_us:7.1f} us ({single_us / cold_single_us:5.2f}x cold)  "
          f"batch {batch_us:7.1f} us/target ({batch_us / cold_batch_us:5.2f}x cold)")


def bench(label, robot, options, shape) -> None:
    model = from_robot(robot, shape, **options)
    lay = layout(model)
    rng = np.random.default_rng(12)
    q_model = rng.uniform(model.domain[:, 0], model.domain[:, 1], (N_TARGETS, model.m))
    full = robot.ets()
    T = full.eval(lay.configuration(q_model)).reshape(-1, 4, 4)
    qlim = np.asarray(robot.qlim)
    # The solver's chain for the model joints: the fixed joints frozen, as ik refines on.
    sub = rtb.ETS([rtb.ET.SE3(et.A(lay.fixed[et.jindex])) if et.isjoint and et.jindex in lay.fixed
                   else et for et in full])
    residual = 0.125 * TOL ** 2
    ik(model, robot, T[:10])                                    # compile and cache once

    def inside(q, lim):
        return np.all((q >= lim[0]) & (q <= lim[1]), axis=1)

    def full_q(q_sub):
        q = np.empty((q_sub.shape[0], robot.n))
        for j, v in lay.fixed.items():
            q[:, j] = v
        q[:, sorted(lay.joints)] = q_sub
        return q

    def cold(targets):
        return [sub.ik_LM(t, tol=residual) for t in targets]

    def warm(targets, starts):
        return [sub.ik_LM(t, q0=s, tol=residual, slimit=1) for t, s in zip(targets, starts)]

    def solutions(sols):
        q = full_q(np.array([s.q for s in sols]))
        ok = np.array([s.success for s in sols])
        return q, ok

    # ---- accuracy over all targets
    plain = ik(model, robot, T, refine=False)
    refined = ik(model, robot, T, tol=TOL)
    q_cold, ok_cold = solutions(cold(T))
    starts = np.ascontiguousarray(plain.q[:, sorted(lay.joints)])
    q_warm, ok_warm = solutions(warm(T, starts))
    # ---- timings
    Ts = T[:SINGLE]
    single = best_times({
        "plain": lambda: [ik(model, robot, t, refine=False) for t in Ts],
        "refined": lambda: [ik(model, robot, t, tol=TOL) for t in Ts],
        "cold": lambda: cold(Ts),
        "warm": lambda: warm(Ts, starts[:SINGLE])})
    batch = best_times({
        "plain": lambda: ik(model, robot, T, refine=False),
        "refined": lambda: ik(model, robot, T, tol=TOL),
        "warm": lambda: warm(T, starts)}, 3)
    batch["cold"] = best_times({"cold": lambda: cold(T)}, 1)["cold"]
    t_plain_1, t_ref_1, t_cold_1, t_warm_1 = (single[k] / SINGLE for k in
                                              ("plain", "refined", "cold", "warm"))
    t_plain_b, t_ref_b, t_cold_b = (batch[k] / N_TARGETS for k in ("plain", "refined", "cold"))
    t_warm_b = t_plain_b + batch["warm"] / N_TARGETS
    SUMMARY.append((label, shape, t_ref_1 / t_cold_1, 1e6 * t_ref_1, 1e6 * t_cold_1))

    print(f"{label}: {robot.name}, {shape}^{model.m} Chebyshev PSOM over joints "
          f"{list(lay.joints)}, fixed {lay.fixed}, {N_TARGETS} in-range targets")
    us = 1e6
    c1, cb = us * t_cold_1, us * t_cold_b
    report("PSOM alone", plain.success, plain.position_error, plain.orientation_error,
           us * t_plain_1, us * t_plain_b, c1, cb)
    ok = refined.success & inside(refined.q, qlim)
    report("PSOM + refine", ok, refined.position_error, refined.orientation_error,
           us * t_ref_1, us * t_ref_b, c1, cb)
    for name, q, solved, t1, tb in (("ik_LM cold", q_cold, ok_cold, t_cold_1, t_cold_b),
                                    ("ik_LM from the PSOM", q_warm, ok_warm, t_warm_1 + t_plain_1,
                                     t_warm_b)):
        pos, ang = frame_errors(full, q, T)
        good = solved & (pos <= TOL) & (ang <= TOL) & inside(q, qlim)
        report(name, good, pos, ang, us * t1, us * tb, c1, cb)
    seeding = refined.completion.iterations
    iters = refined.iterations - seeding
    print(f"  PSOM search steps mean {plain.iterations.mean():.2f} alone, {seeding.mean():.2f} "
          f"as the refinement's start (SEED_STEPS = {SEED_STEPS}); refinement "
          f"iterations mean {iters.mean():.2f}, max {iters.max()}; refined joints all inside "
          f"the limits: {bool(inside(refined.q, qlim).all())}")


ANALYTIC_CONFIGS = ("lun", "lud", "lfn", "lfd", "run", "rud", "rfn", "rfd")


def _timed(run, repeats=3):
    best, out = np.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = run()
        best = min(best, time.perf_counter() - t0)
    return best, out


def workspace_table(n_targets: int = 300) -> None:
    """The whole-workspace table (issue 23): targets from joint values drawn uniformly inside
    the full joint limits; psom.robotics.workspace against the toolbox's ik_LM with its random
    restarts (defaults: up to 100 searches) and, for the Puma 560, its analytic ikine_a."""
    from psom.robotics import workspace

    us = 1e6 / n_targets
    print(f"whole workspace: {n_targets} targets over the full joint limits; tol {TOL:g}; "
          "single = one call per target (best of 3), warm = q0 the truth +- 2 degrees")
    print("  success: the workspace's, a plain 3^n from_robot model's over the limits "
          "('plain'), the toolbox's ik_LM with its restarts (same targets)")
    print(f"  {'robot':12s} {'build s':>7s} {'success':>8s} {'plain':>8s} {'ik_LM':>8s} "
          f"{'single us':>9s} {'ik_LM us':>8s} {'ratio':>5s} {'warm us':>7s} {'LM warm':>7s} "
          f"{'ratio':>5s}")
    for make in (rtb.models.DH.Puma560, rtb.models.DH.UR5, rtb.models.DH.IRB140,
                 rtb.models.DH.KR5, rtb.models.DH.Panda, rtb.models.URDF.LBR):
        robot = make()
        ets = robot.ets()
        lo, hi = robot.qlim
        rng = np.random.default_rng(23)
        q = rng.uniform(lo, hi, (n_targets, robot.n))
        T = np.ascontiguousarray(ets.eval(q).reshape(-1, 4, 4))
        q0 = q + np.radians(2.0) * rng.choice([-1.0, 1.0], q.shape)
        t0 = time.perf_counter()
        ws = workspace(robot)
        ik(ws, robot, T[0])                          # builds the seed grid and the solver
        build = time.perf_counter() - t0
        t_one, _ = _timed(lambda: [ik(ws, robot, T[i]) for i in range(n_targets)])
        r = ik(ws, robot, T)
        plain = ik(from_robot(robot, 3), robot, T)
        t_warm, _ = _timed(lambda: [ik(ws, robot, T[i], q0=q0[i]) for i in range(n_targets)])
        t_lm, sols = _timed(lambda: [ets.ik_LM(T[i], joint_limits=True, tol=TOL ** 2 / 8)
                                     for i in range(n_targets)], repeats=1)
        q_lm = np.array([sol.q for sol in sols])
        pos, ang = frame_errors(ets, q_lm, T)
        within = np.all((q_lm >= lo) & (q_lm <= hi), axis=1)
        lm_ok = np.array([bool(sol.success) for sol in sols]) & (pos <= TOL) & (ang <= TOL) & \
            within
        t_lmw, _ = _timed(lambda: [ets.ik_LM(T[i], q0=q0[i], slimit=1, joint_limits=True,
                                             tol=TOL ** 2 / 8) for i in range(n_targets)])
        print(f"  {robot.name[:12]:12s} {build:7.2f} {r.success.mean():8.4f} "
              f"{plain.success.mean():8.4f} {lm_ok.mean():8.4f} "
              f"{us * t_one:9.1f} {us * t_lm:8.1f} {t_one / t_lm:5.2f} {us * t_warm:7.1f} "
              f"{us * t_lmw:7.1f} {t_warm / t_lmw:5.2f}")
        if robot.name != "Puma 560":
            continue
        t_all, every = _timed(lambda: ik(ws, robot, T, solutions="all"), repeats=1)
        t_a, analytic = _timed(lambda: [[robot.ikine_a(T[i], config=c) for c in ANALYTIC_CONFIGS]
                                        for i in range(n_targets)], repeats=1)
        total = hit = 0
        for b in range(n_targets):
            for sol in analytic[b]:
                qa = np.asarray(sol.q)
                if not sol.success or np.abs(robot.fkine(qa).A - T[b]).max() > 1e-6:
                    continue
                turns = qa[:, None] + 2 * np.pi * np.arange(-2, 3)
                if not np.all(np.any((turns >= lo[:, None]) & (turns <= hi[:, None]), axis=1)):
                    continue
                total += 1
                near = np.abs((every[b] - qa + np.pi) % (2 * np.pi) - np.pi)
                hit += bool(len(every[b]) and np.any(np.all(near < 1e-6, axis=1)))
        print(f"  Puma 560 solutions='all': {hit}/{total} = {hit / total:.4f} of ikine_a's "
              f"solutions inside the limits, {np.mean([len(e) for e in every]):.2f} per target; "
              f"{us * t_all:.0f} us per target (one batch call) vs ikine_a {us * t_a:.0f} us "
              "(8 configurations)")


def main() -> None:
    global N_TARGETS, SINGLE
    warnings.filterwarnings("ignore", message="multiple end-effectors")
    args = sys.argv[1:]
    if args[:1] == ["--workspace"]:
        workspace_table(int(args[2]) if args[1:2] == ["--targets"] else 300)
        return
    if args[:1] == ["--targets"]:
        N_TARGETS = int(args[1])
        SINGLE = min(SINGLE, N_TARGETS)
        args = args[2:]
    print(f"psom.robotics vs roboticstoolbox {rtb.__version__} ik_LM; tol {TOL:g} (m, rad); "
          f"single: best of {REPEATS} over {SINGLE} targets; batch: one call, {N_TARGETS} "
          "targets")
    shapes = [int(a) for a in args] or SHAPES
    for shape in shapes:
        for label, robot, options in robots():
            bench(label, robot, options, shape)
    print("single target, refined ik / cold ik_LM (the issue's target: <= 0.25):")
    for label, shape, ratio, ours, theirs in SUMMARY:
        print(f"  {label:24s} {shape}^6  {ratio:5.2f}x  ({ours:6.1f} us vs {theirs:6.1f} us)")


if __name__ == "__main__":
    main()
