"""Control-loop costs of psom.robotics.ik (issue 23): per-call ``bounds``, a warm start
``q0`` and ``ik_path`` on a 6-joint arm.

One UR5 goal frame, called 100 times per batch, the modes interleaved (best of 200
batches, so that a change of the shared machine's load hits them alike): ``ik`` alone,
with the robot's limits as ``bounds`` (the same array each call, and a new array each
call), and warm-started from ``q0`` (the answer + 0.02 rad). Then ``ik_path`` along a
500-step circle on a UR5 and a Puma 560 (one C++ call, each step warm-started), against
the toolbox's warm ``ik_LM`` (one search from the previous answer) per step.

Run: python benchmarks/bench_robotics_control.py
"""

from __future__ import annotations

import time

import numpy as np
import roboticstoolbox as rtb
from spatialmath import SE3

from psom import robotics


def interleaved(runs: dict, repeats: int = 200, calls: int = 100) -> dict:
    best = dict.fromkeys(runs, np.inf)
    for _ in range(repeats):
        for name, run in runs.items():
            t0 = time.perf_counter()
            run()
            best[name] = min(best[name], (time.perf_counter() - t0) / calls * 1e6)
    return best


def main() -> None:
    ur5 = rtb.models.DH.UR5()
    ranges = np.radians([[-90, 90], [-150, -30], [30, 150], [-150, -30], [-150, -30], [-90, 90]])
    model = robotics.from_robot(ur5, 3, ranges=ranges)
    T = ur5.fkine([0.2, -1.0, 1.2, -1.5, -1.5, 0.3]).A
    full = np.ascontiguousarray(ur5.qlim.T)
    fresh = [full + np.array([1e-9, -1e-9]) * i for i in range(100)]   # same answers
    q0 = robotics.ik(model, ur5, T).q + 0.02
    ets = ur5.ets()
    best = interleaved({
        "ik": lambda: [robotics.ik(model, ur5, T) for _ in range(100)],
        "ik, bounds (same array)": lambda: [robotics.ik(model, ur5, T, bounds=full)
                                            for _ in range(100)],
        "ik, bounds (new array)": lambda: [robotics.ik(model, ur5, T, bounds=b) for b in fresh],
        "ik, q0": lambda: [robotics.ik(model, ur5, T, q0=q0) for _ in range(100)],
        "ik_LM warm": lambda: [ets.ik_LM(T, q0=q0, slimit=1, joint_limits=True)
                               for _ in range(100)],
    })
    print("UR5, 3^6 pose model, one goal, us per call (best of 200 x 100, interleaved):")
    for name, us in best.items():
        print(f"  {name:26s} {us:7.2f}")
    print(f"  bounds extra: {best['ik, bounds (same array)'] - best['ik']:.2f} us (same), "
          f"{best['ik, bounds (new array)'] - best['ik']:.2f} us (new)")
    for make, q_mid in ((rtb.models.DH.UR5, [0.2, -1.0, 1.2, -1.5, -1.5, 0.3]),
                        (rtb.models.DH.Puma560, [0.3, 0.5, -2.4, 0.2, 0.7, 0.4]),
                        (rtb.models.DH.Panda, [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])):
        robot = make()
        path_model = robotics.from_robot(robot, 3)
        T0 = robot.fkine(q_mid)
        u = np.linspace(0.0, 1.0, 500)
        path = np.stack([(T0 * SE3.Trans(0.1 * np.cos(2 * np.pi * v) - 0.1,
                                         0.1 * np.sin(2 * np.pi * v),
                                         0.03 * np.sin(4 * np.pi * v))).A for v in u])
        robotics.ik_path(path_model, robot, path[:3])
        def follow(path_model=path_model, robot=robot, path=path):
            return robotics.ik_path(path_model, robot, path)

        t_path = min(_time(follow) for _ in range(5))
        r = follow()

        ets = robot.ets()

        def lm_path(q=r.q[0], path=path, chain=ets):
            for goal in path:
                q = chain.ik_LM(goal, q0=q, slimit=1, joint_limits=True).q

        t_lm = min(_time(lm_path) for _ in range(3))
        extra = ""
        if robot.n > 6:     # redundant: the modulated PSOM search, the former refined path's
            def modulated(path_model=path_model, robot=robot, path=path):
                return robotics.ik_path(path_model, robot, path[:50], refine=False)

            t_mod = min(_time(modulated) for _ in range(2))
            extra = f"; modulated search (refine=False) {t_mod / 50 * 1e6:.0f} us/step"
        print(f"{robot.name}: ik_path {t_path / len(path) * 1e6:.1f} us/step (success "
              f"{r.success.mean():.3f}, largest joint step {np.abs(np.diff(r.q, axis=0)).max():.4f}"
              f" rad); warm ik_LM per step {t_lm / len(path) * 1e6:.1f} us{extra}")


def _time(run) -> float:
    t0 = time.perf_counter()
    run()
    return time.perf_counter() - t0


if __name__ == "__main__":
    main()
