"""Completion speed on the 6-DOF Puma 3^6 Chebyshev PSOM (issue 15), side by side in one run.

Prints, for psom's search (its C++ core, the only one: the NumPy engine left psom):
- completions per second for a batch of inverse-kinematics queries (9 input components:
  position, approach and normal vectors) with ``workers=1`` and with the default (every
  core), the mean LM iterations, the share of matched queries and the position error
  after the true forward kinematics (the accuracy must not drop with speed);
- the flop rate those completions achieve, as a fraction of this machine's float64 GEMM
  rate (2000 x 2000 matmul, all cores) measured in the same run;
- the single-query latency through ``model.complete`` and through a prepared
  ``model.mapping`` (median over queries);
- the Robotics Toolbox's compiled ``ETS.ik_LM`` on Puma 560 poses (its own model, cold
  start), when roboticstoolbox is installed: latency, iterations, success, error;
- the speed-up over a naive per-query ``scipy.optimize.least_squares`` completion;
- fresh processes: ``import psom`` against ``import numpy, scipy.linalg``, and the first
  completion of a process (nothing compiles at run time).

Timings on a shared machine are noisy: compare the ratios printed from one run, and run
it several times. Run: ``python benchmarks/bench_completion.py [--batch 10000] [--repeat 3]``
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
import warnings

import numpy as np
from scipy.optimize import least_squares

from psom._evaluation import ManifoldEvaluator
from psom._search import start_points, worker_count
from psom.tasks.puma import inverse_6dof_problem


def gemm_rate(n: int = 2000, repeat: int = 3) -> float:
    a = np.random.default_rng(0).random((n, n))
    a @ a
    best = min(_timed(lambda: a @ a) for _ in range(repeat))
    return 2.0 * n**3 / best


def _timed(f) -> float:
    t = time.perf_counter()
    f()
    return time.perf_counter() - t


def flops_per_evaluation(model, columns: int, order: int) -> float:
    """Multiply-adds x 2 of the two-group contraction for one query (see psom._evaluation)."""
    ev = ManifoldEvaluator(model.bases, model.weights, tuple(range(columns)))
    p = len(ev.g1.axes)
    c1 = 1 + p if order else 1
    c2 = 1 + (model.m - p) if order else 1
    n1, n2 = ev.g1.size, ev.g2.size
    return 2.0 * c2 * n2 * columns * n1 + 2.0 * c2 * columns * n1 * c1


def flops_needed(model, result, inputs: int) -> float:
    """Flops the search needs: value and Jacobian of the inputs at the start and at every
    trial step, and w(s*) in all d components once (whichever engine, however computed)."""
    jacobians = result.iterations.sum() + len(result)
    return (jacobians * flops_per_evaluation(model, inputs, 1)
            + len(result) * flops_per_evaluation(model, model.d, 0))


def naive_completion(model, x, p, inputs):
    """Per-query scipy least_squares from the same start node: the baseline."""
    root = np.sqrt(p[inputs])
    s0 = start_points(model.flat_weights[:, inputs], x[None, inputs], p[None, inputs],
                      model.nodes)[0]

    def residual(s):
        return root * (model(s, components=inputs) - x[inputs])

    def jac(s):
        return root[:, None] * model.jacobian(s, components=inputs)

    return least_squares(residual, s0, jac=jac, method="lm", xtol=1e-6).x


def median_latency(f, count: int) -> float:
    times = []
    for b in range(count):
        t = time.perf_counter()
        f(b)
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def toolbox_ik(problem, count: int, rng):
    """roboticstoolbox's C++ ETS.ik_LM on Puma 560 poses from the book's joint ranges, or None.

    Returns the median latency (s), mean iterations, success share and the position errors (mm)
    of its answers after its own forward kinematics."""
    try:
        import roboticstoolbox as rtb
    except ImportError:
        return None
    ets = rtb.models.ETS.Puma560().ets()
    poses = [ets.fkine(q).A for q in problem.sample_angles(count, rng)]
    ets.ik_LM(poses[0])  # warm
    answers = []
    times = []
    for T in poses:
        t = time.perf_counter()
        answers.append(ets.ik_LM(T))
        times.append(time.perf_counter() - t)
    errors = np.array([1000.0 * np.linalg.norm(ets.fkine(a.q).A[:3, 3] - T[:3, 3])
                       for a, T in zip(answers, poses)])
    return (float(np.median(times)), float(np.mean([a.iterations for a in answers])),
            float(np.mean([bool(a.success) for a in answers])), errors)


_FIRST_CALL = """
import time
t0 = time.perf_counter()
import numpy as np
from psom.tasks.puma import inverse_6dof_problem
model, problem = inverse_6dof_problem(3, "chebyshev")
x = problem.queries(problem.sample_angles(1, np.random.default_rng(0)))[0]
t1 = time.perf_counter()
model.complete(x)
t2 = time.perf_counter()
model.complete(x)
print(t2 - t1, time.perf_counter() - t2, t1 - t0)
"""

_IMPORT = "import time; t = time.perf_counter(); import {}; print(time.perf_counter() - t)"


def _fresh(code: str) -> list[str]:
    return subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                          text=True).stdout.split()


def cold_start(runs: int = 3) -> tuple[list[float], list[float], list[float]]:
    """Fresh processes: seconds of ``import psom``, of ``import numpy, scipy.linalg``, and of
    the first compiled completion of a process (after building the model)."""
    psom_s = [float(_fresh(_IMPORT.format("psom"))[0]) for _ in range(runs)]
    base_s = [float(_fresh(_IMPORT.format("numpy, scipy.linalg"))[0]) for _ in range(runs)]
    first_s = [float(_fresh(_FIRST_CALL)[0]) for _ in range(runs)]
    return psom_s, base_s, first_s


def accuracy(problem, result, X) -> str:
    err = problem.position_error(problem.angles(result.x), X)
    return (f"matched {np.mean(result.success):.2%}, position error mean {err.mean():.2f} / "
            f"99th pct {np.percentile(err, 99):.1f} / max {err.max():.1f} mm")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=10_000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--singles", type=int, default=500, help="queries for the latencies")
    parser.add_argument("--naive", type=int, default=200, help="queries for the naive baseline")
    parser.add_argument("--no-cold", action="store_true", help="skip the cold-start runs")
    args = parser.parse_args()
    warnings.simplefilter("ignore")  # status warnings of single unmatched queries

    model, problem = inverse_6dof_problem(3, "chebyshev")
    rng = np.random.default_rng(0)
    q = problem.sample_angles(args.batch, rng)
    X = problem.queries(q)
    P = np.where(np.isnan(X), 0.0, model.metric_weights)
    inputs = np.flatnonzero(P[0] > 0)
    V = np.ascontiguousarray(X[:, inputs])

    engines = ["core"]  # psom's one search (the C++ core)
    cores = worker_count(-1)
    runs = [(engine, workers) for engine in engines for workers in (1, -1)]
    times: dict = {run: [] for run in runs}
    # process CPU time of the workers=1 runs: other jobs on a shared machine disturb it less
    # than the wall clock (which counts the time this process waits for a core)
    cpu: dict = {engine: [] for engine in engines}
    results = {}
    model.complete(X[:3000])  # warm caches
    for _ in range(args.repeat):
        for engine, workers in runs:
            t, c = time.perf_counter(), time.process_time()
            results[engine] = model.complete(X, workers=workers)
            times[engine, workers].append(time.perf_counter() - t)
            if workers == 1:
                cpu[engine].append(time.process_time() - c)
    peak = gemm_rate()

    latency = {}
    for engine in engines:
        count = args.singles
        ik = model.mapping(problem.feature_names, problem.angle_names)
        ik(V[0])
        model.complete(X[0])
        latency[engine] = (median_latency(lambda b: model.complete(X[b]), count),
                           median_latency(lambda b, f=ik: f(V[b]), count))
    toolbox = toolbox_ik(problem, min(args.singles, 300), np.random.default_rng(1))

    t = time.perf_counter()
    naive_s = np.array([naive_completion(model, X[b], P[b], inputs) for b in range(args.naive)])
    naive_rate = args.naive / (time.perf_counter() - t)

    print(f"model: 3^6 Chebyshev Puma PSOM, d = {model.d}, {inputs.size} input components, "
          f"batch {args.batch}, {cores} cores, runs of {args.repeat}")
    print(f"float64 GEMM 2000x2000: {peak / 1e9:.1f} GFLOP/s; naive per-query least_squares: "
          f"{naive_rate:,.0f} completions/s")
    for engine in engines:
        result = results[engine]
        flops = flops_needed(model, result, inputs.size)
        agree = np.abs(naive_s - result.s[:args.naive]).max()
        print(f"psom's C++ core: mean LM iterations {result.iterations.mean():.2f}, "
              f"{accuracy(problem, result, X)}, {flops / args.batch / 1e6:.3f} MFLOP per "
              f"completion, max |s - s_naive| {agree:.1e}")
        for workers in (1, -1):
            best = min(times[engine, workers])
            rate = args.batch / best
            label = "workers=1" if workers == 1 else f"default ({cores} workers)"
            print(f"  {label}: {rate:,.0f} completions/s "
                  f"({', '.join(f'{args.batch / t:,.0f}' for t in times[engine, workers])}), "
                  f"{flops / best / 1e9:.1f} GFLOP/s = {flops / best / peak:.1%} of GEMM, "
                  f"{rate / naive_rate:,.0f}x naive")
        print(f"  workers=1, process CPU time: {min(cpu[engine]) / args.batch * 1e6:.1f} us per "
              f"completion, {flops * len(cpu[engine]) / sum(cpu[engine]) / 1e9:.1f} GFLOP/s "
              "per core (mean)")
        single, mapped = latency[engine]
        print(f"  single query (median): complete {single * 1e6:.1f} us, "
              f"prepared mapping {mapped * 1e6:.1f} us")
    if not args.no_cold:
        psom_s, base_s, first_s = cold_start()
        print(f"fresh processes: import psom {', '.join(f'{t:.3f}' for t in psom_s)} s, "
              f"import numpy, scipy.linalg {', '.join(f'{t:.3f}' for t in base_s)} s "
              f"(difference of the medians {np.median(psom_s) - np.median(base_s):+.3f} s); "
              f"first completion {', '.join(f'{t * 1e3:.1f}' for t in first_s)} ms")
    if toolbox is None:
        print("roboticstoolbox not installed: no ik_LM comparison")
    else:
        seconds, iterations, success, errors = toolbox
        mapped = latency[engines[-1]][1]
        print(f"roboticstoolbox ETS.ik_LM (Puma 560, exact model, cold start): "
              f"{seconds * 1e6:.1f} us median, {iterations:.1f} iterations, success "
              f"{success:.1%}, position error max {errors.max():.2g} mm; prepared mapping / "
              f"ik_LM = {mapped / seconds:.2f}")


if __name__ == "__main__":
    main()
